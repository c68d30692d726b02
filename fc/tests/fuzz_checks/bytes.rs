//! A cursor over fuzz input, shared by the fuzz checks of fc and gcs.

/// A cursor over fuzz input. Reads past the end give zeros (or fewer
/// bytes), so every input is a valid program.
#[derive(Clone, Debug)]
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn u8(&mut self) -> u8 {
        match self.data.split_first() {
            Some((&b, rest)) => {
                self.data = rest;
                b
            }
            None => 0,
        }
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    pub fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }

    /// Up to `n` bytes.
    pub fn take(&mut self, n: usize) -> &'a [u8] {
        let (a, b) = self.data.split_at(n.min(self.data.len()));
        self.data = b;
        a
    }

    /// Everything left.
    pub fn rest(&mut self) -> &'a [u8] {
        self.take(self.data.len())
    }

    /// One of `values`, or (index past the end) a raw value from `raw`.
    pub fn pick<T: Copy>(&mut self, values: &[T], raw: impl FnOnce(&mut Self) -> T) -> T {
        let i = self.u8() as usize;
        match values.get(i % (values.len() + 1)) {
            Some(&v) => v,
            None => raw(self),
        }
    }
}

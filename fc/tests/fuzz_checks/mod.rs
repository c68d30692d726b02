//! The fuzz harnesses of fc as plain functions, one module per target.
//!
//! Each `check(data)` interprets fuzz input and panics when an invariant
//! breaks. The libFuzzer targets in `fc/fuzz/fuzz_targets` (nightly,
//! `cargo fuzz`) call them, and `fc/tests/fuzz_regressions.rs` replays the
//! committed corpus and every crash found through the same functions on
//! stable.

// Each fuzz target uses one module of these. PING and the older
// MAV_CMD_REQUEST_* are deprecated in the dialect; clients still send them.
#![allow(dead_code, deprecated)]

pub mod decoder;
pub mod flash_store;
pub mod inbound;
pub mod param_image;
pub mod vehicle;

/// Whether the check `name` is switched off by `VETOR_FUZZ_KNOWN`
/// (comma-separated names), to fuzz on past a bug already found and
/// reported. The regression tests never set it.
pub fn known(name: &str) -> bool {
    static KNOWN: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    KNOWN
        .get_or_init(|| std::env::var("VETOR_FUZZ_KNOWN").unwrap_or_default().split(',').map(str::to_owned).collect())
        .iter()
        .any(|k| k == name)
}

/// Whether `VETOR_FUZZ_TRACE` is set: the stateful harness then prints its
/// state after each operation (to read a crash input).
pub fn tracing() -> bool {
    static TRACE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TRACE.get_or_init(|| std::env::var_os("VETOR_FUZZ_TRACE").is_some())
}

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

/// Float bit patterns worth trying anywhere: signed zeros, ones, extremes,
/// NaNs and infinities.
pub const SPECIAL_F32: [f32; 12] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    f32::MIN_POSITIVE,
    f32::MAX,
    f32::MIN,
    f32::EPSILON,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
];

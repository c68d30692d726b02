//! The one fixed-size FIFO of the flight controller: queued messages, the
//! operator's events, the transmit bytes. No allocation; a full ring refuses
//! what is pushed (the caller counts or drops it), never overwrites.
//!
//! (`drivers::spsc` is the other ring: bytes handed from an interrupt to the
//! main loop, with atomics; this one is for one context.)

/// `N` slots of `T`, oldest first.
#[derive(Clone, Debug)]
pub struct Ring<T: Copy, const N: usize> {
    buf: [T; N],
    head: usize,
    len: usize,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    /// Empty; `fill` only initialises the slots (never read before written).
    pub const fn new(fill: T) -> Self {
        Self { buf: [fill; N], head: 0, len: 0 }
    }

    pub const fn len(&self) -> usize {
        self.len
    }

    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Slots still free.
    pub const fn free(&self) -> usize {
        N - self.len
    }

    /// Appends `x`; `false` (and nothing changed) when full.
    pub fn push(&mut self, x: T) -> bool {
        if self.len == N {
            return false;
        }
        self.buf[(self.head + self.len) % N] = x;
        self.len += 1;
        true
    }

    /// Appends all of `xs`, or nothing (`false`) when they do not fit.
    pub fn push_slice(&mut self, xs: &[T]) -> bool {
        if xs.len() > self.free() {
            return false;
        }
        let tail = (self.head + self.len) % N;
        let first = xs.len().min(N - tail);
        self.buf[tail..tail + first].copy_from_slice(&xs[..first]);
        self.buf[..xs.len() - first].copy_from_slice(&xs[first..]);
        self.len += xs.len();
        true
    }

    /// Takes the oldest.
    pub fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let x = self.buf[self.head];
        self.consume(1);
        Some(x)
    }

    /// The longest contiguous run of the oldest items.
    pub fn front(&self) -> &[T] {
        let end = (self.head + self.len).min(N);
        &self.buf[self.head..end]
    }

    /// Drops the `n` oldest (at most all of them).
    pub fn consume(&mut self, n: usize) {
        let n = n.min(self.len);
        self.head = (self.head + n) % N;
        self.len -= n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_come_out_in_the_order_they_went_in_across_the_wrap() {
        let mut r = Ring::<u32, 4>::new(0);
        for round in 0..5u32 {
            assert!(r.push(round * 10) && r.push(round * 10 + 1) && r.push(round * 10 + 2));
            assert_eq!(r.pop(), Some(round * 10));
            assert_eq!(r.pop(), Some(round * 10 + 1));
            assert_eq!(r.pop(), Some(round * 10 + 2));
            assert!(r.is_empty());
        }
    }

    #[test]
    fn a_full_ring_refuses_and_keeps_what_it_has() {
        let mut r = Ring::<u8, 3>::new(0);
        assert!(r.push(1) && r.push(2) && r.push(3));
        assert!(!r.push(4));
        assert!(!r.push_slice(&[9]));
        assert_eq!((r.len(), r.free()), (3, 0));
        assert_eq!([r.pop(), r.pop(), r.pop(), r.pop()], [Some(1), Some(2), Some(3), None]);
    }

    #[test]
    fn a_slice_is_queued_whole_or_not_at_all_and_read_back_in_runs() {
        let mut r = Ring::<u8, 8>::new(0);
        assert!(r.push_slice(&[1, 2, 3, 4, 5, 6]));
        r.consume(5);
        // Four bytes from slot 6: two before the end, two wrapped.
        assert!(r.push_slice(&[7, 8, 9, 10]));
        assert!(!r.push_slice(&[0; 4]), "3 free, 4 asked: refused whole");
        assert_eq!(r.front(), &[6, 7, 8]);
        r.consume(3);
        assert_eq!(r.front(), &[9, 10]);
        r.consume(10);
        assert!(r.is_empty());
    }
}

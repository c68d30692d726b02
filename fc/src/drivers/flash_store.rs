//! The parameter image in flash, safe against a power cut during a write.
//!
//! The region holds two banks of [`BANK_PAGES`] pages. A bank is a 16-byte
//! header (magic, sequence number, payload length, CRC-32 of sequence,
//! length and payload, all little-endian) followed by the payload. `load`
//! takes the valid bank with the newest sequence number; `store` writes the
//! other bank with the next sequence number and reads it back. A bank counts
//! only when its CRC checks, so a store cut short in any page leaves the
//! previous image as the newest valid one, and the bank holding that image
//! is never written. The header page goes last, so a bank carries a new
//! sequence number only once its payload is in place.

use crate::hal::{FlashError, FlashPages, ParamStorage};
use common::param::Crc32;

/// Pages per bank. The parameter table only grows (append-only indices):
/// 16 pages of 256 B (the Due's region is 32) leave room for about twice
/// today's table. (At 8 pages a bank held 90 parameters; a vehicle whose
/// newest image was in the old second bank boots on the first's.)
pub const BANK_PAGES: usize = 16;
const HEADER_LEN: usize = 16;
/// Largest page this store handles (its page buffers live on the stack).
const MAX_PAGE_SIZE: usize = 256;
const MAGIC: u32 = u32::from_le_bytes(*b"VTPB");
const ERASED: u8 = 0xFF;

// The Due's 256-byte pages hold today's image (parameters and signing key).
const _: () = assert!(HEADER_LEN + crate::vehicle::IMAGE_LEN <= BANK_PAGES * MAX_PAGE_SIZE);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StoreError {
    Flash(FlashError),
    /// The image does not fit in a bank.
    TooLarge,
    /// The stored image is longer than the buffer given to `load`.
    BufferTooSmall,
    /// A written page read back different.
    Verify,
}

impl From<FlashError> for StoreError {
    fn from(e: FlashError) -> Self {
        StoreError::Flash(e)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Header {
    seq: u32,
    len: u32,
    crc: u32,
}

impl Header {
    fn for_image(seq: u32, image: &[u8]) -> Self {
        let len = image.len() as u32;
        let mut crc = Crc32::new();
        crc.update(&seq.to_le_bytes());
        crc.update(&len.to_le_bytes());
        crc.update(image);
        Self { seq, len, crc: crc.finish() }
    }

    fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        for (k, w) in [MAGIC, self.seq, self.len, self.crc].into_iter().enumerate() {
            b[4 * k..4 * k + 4].copy_from_slice(&w.to_le_bytes());
        }
        b
    }

    fn decode(b: &[u8; HEADER_LEN]) -> Option<Self> {
        let w = |k: usize| u32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]]);
        (w(0) == MAGIC).then(|| Self { seq: w(1), len: w(2), crc: w(3) })
    }
}

/// `a` was stored after `b` (sequence numbers wrap).
fn newer(a: u32, b: u32) -> bool {
    (a.wrapping_sub(b) as i32) > 0
}

/// [`ParamStorage`] over two banks of a [`FlashPages`] region.
#[derive(Debug)]
pub struct TwoBankStore<F> {
    flash: F,
}

impl<F: FlashPages> TwoBankStore<F> {
    const BANK_LEN: usize = BANK_PAGES * F::PAGE_SIZE;
    /// Largest image a bank holds.
    pub const CAPACITY: usize = Self::BANK_LEN - HEADER_LEN;
    const FITS: () = {
        assert!(F::PAGE_SIZE >= HEADER_LEN && F::PAGE_SIZE <= MAX_PAGE_SIZE, "unsupported flash page size");
        assert!(2 * BANK_PAGES <= F::PAGE_COUNT, "the flash region holds fewer than two banks");
        assert!(HEADER_LEN + crate::vehicle::IMAGE_LEN <= Self::BANK_LEN, "the parameter image does not fit a bank");
    };

    pub fn new(flash: F) -> Self {
        let () = Self::FITS;
        Self { flash }
    }

    pub fn flash_mut(&mut self) -> &mut F {
        &mut self.flash
    }

    fn bank_offset(bank: usize) -> usize {
        bank * Self::BANK_LEN
    }

    /// The bank's header if the bank checks (magic, length, CRC).
    fn valid_header(&mut self, bank: usize) -> Option<Header> {
        let base = Self::bank_offset(bank);
        let mut raw = [0u8; HEADER_LEN];
        self.flash.read(base, &mut raw);
        let h = Header::decode(&raw)?;
        let len = h.len as usize;
        if len > Self::CAPACITY {
            return None;
        }
        let mut crc = Crc32::new();
        crc.update(&raw[4..12]);
        let mut chunk = [0u8; MAX_PAGE_SIZE];
        let mut at = 0;
        while at < len {
            let n = (len - at).min(MAX_PAGE_SIZE);
            self.flash.read(base + HEADER_LEN + at, &mut chunk[..n]);
            crc.update(&chunk[..n]);
            at += n;
        }
        (crc.finish() == h.crc).then_some(h)
    }

    /// The newest valid bank and its header.
    fn newest(&mut self) -> Option<(usize, Header)> {
        match (self.valid_header(0), self.valid_header(1)) {
            (Some(a), Some(b)) => Some(if newer(b.seq, a.seq) { (1, b) } else { (0, a) }),
            (Some(a), None) => Some((0, a)),
            (None, Some(b)) => Some((1, b)),
            (None, None) => None,
        }
    }

    /// Page `page` of a bank holding `header` and `image`, erased beyond.
    fn page_bytes(header: &[u8; HEADER_LEN], image: &[u8], page: usize, out: &mut [u8]) {
        let start = page * F::PAGE_SIZE;
        for (k, b) in out.iter_mut().enumerate() {
            let at = start + k;
            *b = if at < HEADER_LEN { header[at] } else { image.get(at - HEADER_LEN).copied().unwrap_or(ERASED) };
        }
    }

    /// Write `image` with sequence number `seq` to `bank`, header page last,
    /// and read it back.
    fn write_bank(&mut self, bank: usize, seq: u32, image: &[u8]) -> Result<(), StoreError> {
        let header = Header::for_image(seq, image).encode();
        let pages = (HEADER_LEN + image.len()).div_ceil(F::PAGE_SIZE);
        let first_page = bank * BANK_PAGES;
        let mut buf = [0u8; MAX_PAGE_SIZE];
        let page = &mut buf[..F::PAGE_SIZE];
        for p in (1..pages).chain(0..1) {
            Self::page_bytes(&header, image, p, page);
            self.flash.write_page(first_page + p, page)?;
        }
        let mut back = [0u8; MAX_PAGE_SIZE];
        let back = &mut back[..F::PAGE_SIZE];
        for p in 0..pages {
            Self::page_bytes(&header, image, p, page);
            self.flash.read(Self::bank_offset(bank) + p * F::PAGE_SIZE, back);
            if page != back {
                return Err(StoreError::Verify);
            }
        }
        Ok(())
    }
}

impl<F: FlashPages> ParamStorage for TwoBankStore<F> {
    type Error = StoreError;

    fn load(&mut self, buf: &mut [u8]) -> Result<usize, StoreError> {
        let Some((bank, h)) = self.newest() else { return Ok(0) };
        let len = h.len as usize;
        let out = buf.get_mut(..len).ok_or(StoreError::BufferTooSmall)?;
        self.flash.read(Self::bank_offset(bank) + HEADER_LEN, out);
        Ok(len)
    }

    fn store(&mut self, image: &[u8]) -> Result<(), StoreError> {
        if image.len() > Self::CAPACITY {
            return Err(StoreError::TooLarge);
        }
        let (bank, seq) = match self.newest() {
            Some((bank, h)) => (1 - bank, h.seq.wrapping_add(1)),
            None => (0, 0),
        };
        self.write_bank(bank, seq, image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::param::{self, ParamSet};

    const PAGE: usize = 256;
    const PAGES: usize = 32;

    /// How a page write cut short by a power loss leaves the page.
    #[derive(Clone, Copy, Debug)]
    enum Cut {
        /// Erased, nothing programmed.
        Erased,
        /// Erased, then the first half programmed.
        HalfWritten,
        /// Arbitrary bits.
        Garbage,
    }

    /// RAM flash that can lose power after a number of page writes.
    struct RamFlash {
        mem: Vec<u8>,
        /// Page writes that complete before the power goes.
        writes_before_cut: Option<usize>,
        cut: Cut,
        powered: bool,
        /// Every write reports this error and changes nothing.
        fail: Option<FlashError>,
        /// Writes report success but this byte offset stays unchanged.
        stuck_byte: Option<usize>,
        writes: usize,
        noise: u32,
    }

    impl RamFlash {
        fn new() -> Self {
            Self {
                mem: vec![ERASED; PAGE * PAGES],
                writes_before_cut: None,
                cut: Cut::Garbage,
                powered: true,
                fail: None,
                stuck_byte: None,
                writes: 0,
                noise: 0x1234_5678,
            }
        }

        /// Power comes back: the contents stay, the fault settings go.
        fn reboot(mut self) -> Self {
            self.powered = true;
            self.writes_before_cut = None;
            self
        }

        fn next_noise(&mut self) -> u8 {
            // xorshift32
            self.noise ^= self.noise << 13;
            self.noise ^= self.noise >> 17;
            self.noise ^= self.noise << 5;
            self.noise as u8
        }
    }

    impl FlashPages for RamFlash {
        const PAGE_SIZE: usize = PAGE;
        const PAGE_COUNT: usize = PAGES;

        fn read(&mut self, offset: usize, buf: &mut [u8]) {
            buf.copy_from_slice(&self.mem[offset..offset + buf.len()]);
        }

        fn write_page(&mut self, page: usize, data: &[u8]) -> Result<(), FlashError> {
            assert!(self.powered, "no writes after the power is gone");
            assert_eq!(data.len(), PAGE);
            if page >= PAGES {
                return Err(FlashError::OutOfRange);
            }
            if let Some(e) = self.fail {
                return Err(e);
            }
            let at = page * PAGE;
            if self.writes_before_cut == Some(self.writes) {
                self.powered = false;
                for k in 0..PAGE {
                    self.mem[at + k] = match self.cut {
                        Cut::Erased => ERASED,
                        Cut::HalfWritten if k < PAGE / 2 => data[k],
                        Cut::HalfWritten => ERASED,
                        Cut::Garbage => self.next_noise(),
                    };
                }
                // The caller never sees a return: model it as a write that did not finish.
                return Err(FlashError::Timeout);
            }
            self.writes += 1;
            for k in 0..PAGE {
                if self.stuck_byte != Some(at + k) {
                    self.mem[at + k] = data[k];
                }
            }
            Ok(())
        }
    }

    /// A real parameter image with PP_OMEGA_N set to `omega`.
    fn image(omega: f32) -> Vec<u8> {
        let mut ps = ParamSet::default();
        ps.set(param::PP_OMEGA_N, omega).unwrap();
        let mut buf = vec![0u8; ParamSet::encoded_len()];
        let n = ps.encode(&mut buf).unwrap();
        buf.truncate(n);
        buf
    }

    fn loaded(store: &mut TwoBankStore<RamFlash>) -> Vec<u8> {
        let mut buf = vec![0u8; 4096];
        let n = store.load(&mut buf).unwrap();
        buf.truncate(n);
        buf
    }

    #[test]
    fn stores_and_loads_the_newest_image() {
        let mut s = TwoBankStore::new(RamFlash::new());
        assert_eq!(loaded(&mut s), Vec::<u8>::new(), "erased flash: nothing stored");
        for k in 0..5 {
            let img = image(5.0 + k as f32);
            s.store(&img).unwrap();
            assert_eq!(loaded(&mut s), img);
        }
        let mut ps = ParamSet::default();
        ps.decode(&loaded(&mut s)).unwrap();
        assert_eq!(ps.f32(param::PP_OMEGA_N), 9.0);
        // A reboot finds the same.
        let mut s = TwoBankStore::new(s.flash.reboot());
        assert_eq!(loaded(&mut s), image(9.0));
    }

    #[test]
    fn a_power_cut_at_any_page_write_keeps_the_old_or_the_new_image() {
        let (old, new) = (image(11.0), image(12.0));
        let pages = (HEADER_LEN + new.len()).div_ceil(PAGE);
        assert!(pages > 1, "the test must cut between pages too");
        for cut in [Cut::Erased, Cut::HalfWritten, Cut::Garbage] {
            for k in 0..=pages {
                let mut s = TwoBankStore::new(RamFlash::new());
                // Both banks in use: the target bank holds an even older image.
                s.store(&image(10.0)).unwrap();
                s.store(&old).unwrap();
                s.flash.writes = 0;
                s.flash.writes_before_cut = Some(k);
                s.flash.cut = cut;
                let r = s.store(&new);
                let mut s = TwoBankStore::new(s.flash.reboot());
                let got = loaded(&mut s);
                if k == pages {
                    assert_eq!(r, Ok(()));
                    assert_eq!(got, new, "{cut:?}: every page was written");
                } else {
                    assert!(got == old || got == new, "{cut:?}, cut at write {k}: got {} bytes of neither", got.len());
                }
                // And the store goes on working after the reboot.
                let next = image(13.0);
                s.store(&next).unwrap();
                assert_eq!(loaded(&mut s), next);
            }
        }
    }

    #[test]
    fn a_cut_during_the_first_store_leaves_nothing_or_the_image() {
        let img = image(12.0);
        let pages = (HEADER_LEN + img.len()).div_ceil(PAGE);
        for k in 0..pages {
            let mut flash = RamFlash::new();
            flash.writes_before_cut = Some(k);
            let mut s = TwoBankStore::new(flash);
            assert!(s.store(&img).is_err());
            let mut s = TwoBankStore::new(s.flash.reboot());
            let got = loaded(&mut s);
            assert!(got.is_empty() || got == img, "cut at write {k}");
        }
    }

    #[test]
    fn sequence_numbers_wrap() {
        let mut s = TwoBankStore::new(RamFlash::new());
        s.write_bank(0, u32::MAX - 1, &image(5.0)).unwrap();
        s.write_bank(1, u32::MAX, &image(6.0)).unwrap();
        assert_eq!(loaded(&mut s), image(6.0));
        s.store(&image(7.0)).unwrap();
        assert_eq!(s.valid_header(0).map(|h| h.seq), Some(0), "u32::MAX + 1 wraps to 0 in the older bank");
        assert_eq!(loaded(&mut s), image(7.0));
        s.store(&image(8.0)).unwrap();
        assert_eq!(s.valid_header(1).map(|h| h.seq), Some(1));
        assert_eq!(loaded(&mut s), image(8.0));
    }

    #[test]
    fn both_banks_corrupt_reads_as_nothing_stored() {
        let mut s = TwoBankStore::new(RamFlash::new());
        s.store(&image(5.0)).unwrap();
        s.store(&image(6.0)).unwrap();
        // One flipped bit in each bank's payload.
        for bank in 0..2 {
            s.flash.mem[bank * BANK_PAGES * PAGE + HEADER_LEN + 300] ^= 0x08;
        }
        assert_eq!(loaded(&mut s), Vec::<u8>::new());
        // A flipped bit in one bank leaves the other.
        let mut s = TwoBankStore::new(RamFlash::new());
        s.store(&image(5.0)).unwrap();
        s.store(&image(6.0)).unwrap();
        s.flash.mem[BANK_PAGES * PAGE + 5] ^= 0x01; // bank 1's sequence number
        assert_eq!(loaded(&mut s), image(5.0));
    }

    #[test]
    fn a_failed_write_keeps_the_old_image() {
        let mut s = TwoBankStore::new(RamFlash::new());
        s.store(&image(5.0)).unwrap();
        s.flash.fail = Some(FlashError::Locked);
        assert_eq!(s.store(&image(6.0)), Err(StoreError::Flash(FlashError::Locked)));
        assert_eq!(loaded(&mut s), image(5.0));
        // A write that claims success but does not read back is caught.
        s.flash.fail = None;
        s.flash.stuck_byte = Some(BANK_PAGES * PAGE + HEADER_LEN + 40);
        assert_eq!(s.store(&image(6.0)), Err(StoreError::Verify));
        assert_eq!(loaded(&mut s), image(5.0));
        // Retried on good flash, the new image lands.
        s.flash.stuck_byte = None;
        s.store(&image(6.0)).unwrap();
        assert_eq!(loaded(&mut s), image(6.0));
    }

    #[test]
    fn size_limits() {
        let mut s = TwoBankStore::new(RamFlash::new());
        let cap = TwoBankStore::<RamFlash>::CAPACITY;
        assert_eq!(cap, BANK_PAGES * PAGE - HEADER_LEN);
        assert_eq!(s.store(&vec![0x55; cap + 1]), Err(StoreError::TooLarge));
        s.store(&vec![0x55; cap]).unwrap();
        assert_eq!(loaded(&mut s), vec![0x55; cap]);
        s.store(&image(5.0)).unwrap();
        let mut small = [0u8; 100];
        assert_eq!(s.load(&mut small), Err(StoreError::BufferTooSmall));
    }
}

//! The two-bank flash parameter store (`fc::drivers::flash_store`) loading
//! whatever the flash holds, then storing over it, with power cuts.
//!
//! Input: a geometry byte (page size 256 or 224, region of 16 or 20 pages;
//! bits 2 and 3 give bank 0 and bank 1 a good magic and CRC over what the
//! fuzzer put there, so that deep states are reachable), the load buffer
//! size, the flash contents, then a store: image length and bytes, and a
//! fault (none, a power cut after k page writes leaving the page erased,
//! half written or garbage, or a failing write).
//!
//! Checked against a model of the format (header: magic `VTPB`, sequence
//! number, length, CRC-32 of sequence, length and payload): `load` returns
//! the payload of the valid bank with the newest sequence number (wrapping),
//! nothing when neither is valid, `BufferTooSmall` only when the payload
//! does not fit; every read is inside the region; the loaded image goes
//! through the parameter loader's checks. A store writes only the bank that
//! does not hold the newest image, and afterwards (after a reboot) the load
//! gives the new image, or, if the store failed, the old or the new one.

use super::Bytes;
use fc::drivers::flash_store::{BANK_PAGES, StoreError, TwoBankStore};
use fc::hal::{FlashError, FlashPages, ParamStorage};

const HEADER_LEN: usize = 16;
const MAGIC: &[u8; 4] = b"VTPB";
const ERASED: u8 = 0xFF;

/// How a write cut short by a power loss leaves its page.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cut {
    Erased,
    HalfWritten,
    Garbage,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    None,
    /// Power lost during page write number `k` (0-based).
    PowerCut {
        k: usize,
        cut: Cut,
    },
    /// Write number `k` and every one after it fails and changes nothing.
    Fails {
        k: usize,
    },
}

/// RAM flash of `COUNT` pages of `PAGE` bytes, with faults.
#[derive(Clone, Debug)]
pub struct RamFlash<const PAGE: usize, const COUNT: usize> {
    pub mem: Vec<u8>,
    pub fault: Fault,
    pub powered: bool,
    pub writes: usize,
    /// Pages written, in order.
    pub written: Vec<usize>,
    noise: u32,
}

impl<const PAGE: usize, const COUNT: usize> RamFlash<PAGE, COUNT> {
    pub fn new(mem: Vec<u8>) -> Self {
        assert_eq!(mem.len(), PAGE * COUNT);
        Self { mem, fault: Fault::None, powered: true, writes: 0, written: Vec::new(), noise: 0x9E37_79B9 }
    }
}

impl<const PAGE: usize, const COUNT: usize> FlashPages for RamFlash<PAGE, COUNT> {
    const PAGE_SIZE: usize = PAGE;
    const PAGE_COUNT: usize = COUNT;

    fn read(&mut self, offset: usize, buf: &mut [u8]) {
        let end = offset.checked_add(buf.len()).expect("read offset overflows");
        assert!(end <= self.mem.len(), "read of {}..{end} outside the {}-byte region", offset, self.mem.len());
        buf.copy_from_slice(&self.mem[offset..end]);
    }

    fn write_page(&mut self, page: usize, data: &[u8]) -> Result<(), FlashError> {
        assert!(self.powered, "a write after the power went");
        assert_eq!(data.len(), PAGE, "a page write of {} bytes", data.len());
        if page >= COUNT {
            return Err(FlashError::OutOfRange);
        }
        let k = self.writes;
        self.writes += 1;
        let at = page * PAGE;
        match self.fault {
            Fault::Fails { k: from } if k >= from => return Err(FlashError::Command),
            Fault::PowerCut { k: when, cut } if k == when => {
                self.powered = false;
                self.written.push(page);
                for i in 0..PAGE {
                    self.mem[at + i] = match cut {
                        Cut::Erased => ERASED,
                        Cut::HalfWritten if i < PAGE / 2 => data[i],
                        Cut::HalfWritten => ERASED,
                        Cut::Garbage => {
                            self.noise ^= self.noise << 13;
                            self.noise ^= self.noise >> 17;
                            self.noise ^= self.noise << 5;
                            self.noise as u8
                        }
                    };
                }
                return Err(FlashError::Timeout);
            }
            _ => {}
        }
        self.written.push(page);
        self.mem[at..at + PAGE].copy_from_slice(data);
        Ok(())
    }
}

pub fn check(data: &[u8]) {
    let mut b = Bytes::new(data);
    let geometry = b.u8();
    match geometry & 3 {
        0 => run::<256, 32>(geometry, &mut b),
        1 => run::<224, 32>(geometry, &mut b),
        2 => run::<256, 40>(geometry, &mut b),
        _ => run::<224, 40>(geometry, &mut b),
    }
}

fn crc_of(seq: u32, len: u32, payload: &[u8]) -> u32 {
    let mut all = seq.to_le_bytes().to_vec();
    all.extend_from_slice(&len.to_le_bytes());
    all.extend_from_slice(payload);
    common::param::crc32(&all)
}

fn word(mem: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(mem[at..at + 4].try_into().unwrap())
}

/// The model: a bank's (sequence number, payload) if it is valid.
fn model_bank(mem: &[u8], bank_len: usize, bank: usize) -> Option<(u32, &[u8])> {
    let base = bank * bank_len;
    let h = &mem[base..base + HEADER_LEN];
    if &h[..4] != MAGIC {
        return None;
    }
    let (seq, len) = (word(h, 4), word(h, 8));
    if len as usize > bank_len - HEADER_LEN {
        return None;
    }
    let payload = &mem[base + HEADER_LEN..base + HEADER_LEN + len as usize];
    (crc_of(seq, len, payload) == word(h, 12)).then_some((seq, payload))
}

/// The model's load: the newest valid bank (bank 0 on a tie or when the
/// sequence numbers are half the circle apart) and its payload.
fn model_load(mem: &[u8], bank_len: usize) -> Option<(usize, &[u8])> {
    let newer = |a: u32, b: u32| (a.wrapping_sub(b) as i32) > 0;
    match (model_bank(mem, bank_len, 0), model_bank(mem, bank_len, 1)) {
        (Some((sa, pa)), Some((sb, pb))) => Some(if newer(sb, sa) { (1, pb) } else { (0, pa) }),
        (Some((_, p)), None) => Some((0, p)),
        (None, Some((_, p))) => Some((1, p)),
        (None, None) => None,
    }
}

fn run<const PAGE: usize, const COUNT: usize>(geometry: u8, b: &mut Bytes<'_>) {
    let bank_len = BANK_PAGES * PAGE;
    let capacity = bank_len - HEADER_LEN;
    assert_eq!(TwoBankStore::<RamFlash<PAGE, COUNT>>::CAPACITY, capacity);
    let buf_len = match b.u8() {
        0 => b.u16() as usize % (capacity + 64),
        _ => 4096,
    };
    // The flash: fuzz bytes, erased beyond; a good magic and CRC where asked.
    let mut mem = vec![ERASED; PAGE * COUNT];
    let content_len = b.u16() as usize % (mem.len() + 1);
    let content = b.take(content_len);
    mem[..content.len()].copy_from_slice(content);
    for bank in 0..2 {
        if geometry & (4 << bank) != 0 {
            let base = bank * bank_len;
            mem[base..base + 4].copy_from_slice(MAGIC);
            let len = word(&mem, base + 8) as usize % (capacity + 1);
            mem[base + 8..base + 12].copy_from_slice(&(len as u32).to_le_bytes());
            let crc = crc_of(word(&mem, base + 4), len as u32, &mem[base + HEADER_LEN..base + HEADER_LEN + len]);
            mem[base + 12..base + 16].copy_from_slice(&crc.to_le_bytes());
        }
    }
    // Load.
    let mut store = TwoBankStore::new(RamFlash::<PAGE, COUNT>::new(mem.clone()));
    let mut buf = vec![0u8; buf_len];
    let old = model_load(&mem, bank_len);
    match (store.load(&mut buf), old) {
        (Ok(0), None) => {}
        (Ok(n), Some((_, p))) => assert_eq!(&buf[..n], p, "loaded other bytes than the newest valid bank's"),
        (Err(StoreError::BufferTooSmall), Some((_, p))) => assert!(p.len() > buf_len),
        (got, want) => panic!("load gave {got:?}, the model {want:?}"),
    }
    assert!(store.flash_mut().written.is_empty(), "load wrote to flash");
    if let Ok(n) = store.load(&mut buf)
        && n > 0
    {
        super::param_image::load_and_check(&buf[..n]);
    }
    // Store over it.
    let image_len = b.u16() as usize % (capacity + 32);
    let image: Vec<u8> = (0..image_len).map(|i| b.take(1).first().copied().unwrap_or(i as u8)).collect();
    let fault = match b.u8() % 4 {
        0 => Fault::None,
        1 => Fault::Fails { k: b.u8() as usize % 10 },
        c => {
            let cut = [Cut::Erased, Cut::HalfWritten, Cut::Garbage][(c as usize + b.u8() as usize) % 3];
            Fault::PowerCut { k: b.u8() as usize % 10, cut }
        }
    };
    store.flash_mut().fault = fault;
    let result = store.store(&image);
    let flash = store.flash_mut();
    if image.len() > capacity {
        assert_eq!(result, Err(StoreError::TooLarge));
        assert!(flash.written.is_empty() && flash.mem == mem, "a refused store wrote");
        return;
    }
    // Only the bank without the newest image is written.
    let target = match old {
        Some((bank, _)) => 1 - bank,
        None => 0,
    };
    for &p in &flash.written {
        assert!(p / BANK_PAGES == target, "store wrote page {p}, outside bank {target}");
    }
    assert_eq!(result.is_ok(), fault == Fault::None || !fired(fault, flash.writes), "{result:?} under {fault:?}");
    // Reboot and load.
    let mut flash = flash.clone();
    flash.fault = Fault::None;
    flash.powered = true;
    let after = flash.mem.clone();
    let mut store = TwoBankStore::new(flash);
    let mut buf = vec![0u8; 4096];
    let got = store.load(&mut buf).expect("a 4096-byte buffer holds any image");
    let got = &buf[..got];
    assert_eq!(got, model_load(&after, bank_len).map_or(&[][..], |(_, p)| p), "load differs from the model");
    if result.is_ok() {
        assert_eq!(got, &image[..], "a completed store does not load back");
    } else {
        let old = old.map_or(&[][..], |(_, p)| p);
        assert!(got == old || got == &image[..], "after a failed store: neither the old nor the new image");
    }
}

/// Whether the fault happened within `writes` page writes.
fn fired(fault: Fault, writes: usize) -> bool {
    match fault {
        Fault::None => false,
        Fault::PowerCut { k, .. } | Fault::Fails { k } => k < writes,
    }
}

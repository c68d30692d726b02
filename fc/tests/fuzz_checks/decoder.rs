//! `Decoder::push` under fuzzer-chosen chunking.
//!
//! Input: a count byte `n` (mod 32), `n` chunk sizes (0 is an empty push),
//! then the byte stream. The stream is decoded whole, a byte at a time and
//! in the chosen chunks. Checked: no panic; every emitted frame re-checks
//! (layout, fields, CRC against the mavlink crate's own); the three
//! chunkings emit the same frames; the counters account for every byte
//! pushed, at most a frame's worth kept; the work (`bytes_checksummed`) is at
//! most a frame's length per start byte in the stream.

use fc::link::MavlinkVersion;
use fc::link::framer::{Decoder, Frame, MAX_FRAME_LEN, RxStats, STX_V1, STX_V2, crc, crc_extra};

/// What one decoding of the stream gave.
#[derive(Debug)]
pub struct Decoded {
    pub frames: Vec<Vec<u8>>,
    pub stats: RxStats,
}

pub fn check(data: &[u8]) {
    let Some((&n, rest)) = data.split_first() else { return };
    let n = (n as usize % 32).min(rest.len());
    let (sizes, stream) = rest.split_at(n);
    let whole = decode(stream, &[]);
    let bytewise = decode(stream, &[1]);
    let chunked = decode(stream, sizes);
    for d in [&whole, &bytewise, &chunked] {
        check_stats(stream, d);
    }
    if super::tracing() {
        for f in &whole.frames {
            eprintln!("frame: {} bytes, {:02x?}", f.len(), &f[..f.len().min(12)]);
        }
        eprintln!("{:?}", whole.stats);
    }
    assert_eq!(whole.frames, bytewise.frames, "whole vs byte at a time: different frames");
    assert_eq!(whole.frames, chunked.frames, "whole vs chunks {sizes:?}: different frames");
}

/// Whether a frame holds another valid frame after its first byte that
/// ends before it does (one that ends with it loses to the outer frame,
/// the older of two that end together).
pub fn nests_a_frame(raw: &[u8]) -> bool {
    let mut earlier = false;
    Decoder::default().push(&raw[1..], |f| earlier |= !raw.ends_with(f.raw));
    earlier
}

/// Decode `stream` pushed in chunks of `sizes` (cycled; all zero or none:
/// in one push), checking each frame as it comes.
pub fn decode(stream: &[u8], sizes: &[u8]) -> Decoded {
    let mut d = Decoder::default();
    let mut frames = Vec::new();
    let mut on_frame = |f: Frame<'_>| {
        recheck(&f);
        frames.push(f.raw.to_vec());
    };
    if sizes.iter().all(|&s| s == 0) {
        d.push(stream, &mut on_frame);
    } else {
        let mut at = 0;
        for &s in sizes.iter().cycle() {
            if at == stream.len() {
                break;
            }
            let end = (at + s as usize).min(stream.len());
            d.push(&stream[at..end], &mut on_frame);
            at = end;
        }
    }
    // Nothing more comes out of an empty push.
    d.push(&[], |_| panic!("a frame from an empty push"));
    Decoded { frames, stats: d.stats() }
}

/// An emitted frame is a MAVLink frame of the dialect with a good CRC, and
/// its fields are the raw bytes' own.
pub fn recheck(f: &Frame<'_>) {
    let r = f.raw;
    assert!(r.len() <= MAX_FRAME_LEN, "frame of {} bytes", r.len());
    let v2 = match r[0] {
        STX_V1 => false,
        STX_V2 => true,
        b => panic!("frame starts with {b:#04x}"),
    };
    assert_eq!(f.version, if v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 });
    let header = if v2 { 10 } else { 6 };
    assert!(r.len() >= header + 2, "frame of {} bytes", r.len());
    let len = r[1] as usize;
    let signed = v2 && r[2] & 0x01 != 0;
    if v2 {
        assert_eq!(r[2] & !0x01, 0, "unsupported incompatibility flags {:#04x}", r[2]);
    }
    assert_eq!(r.len(), header + len + 2 + if signed { 13 } else { 0 }, "frame length vs payload length {len}");
    let (seq, sys, comp, id) = if v2 {
        (r[4], r[5], r[6], u32::from_le_bytes([r[7], r[8], r[9], 0]))
    } else {
        (r[2], r[3], r[4], r[5] as u32)
    };
    assert_eq!((f.sequence, f.system_id, f.component_id, f.message_id), (seq, sys, comp, id));
    assert_eq!(f.payload, &r[header..header + len]);
    let extra = crc_extra(id).unwrap_or_else(|| panic!("a frame of message {id}, outside the dialect"));
    let sum = crc(&r[1..header + len], extra);
    assert_eq!(sum, mavlink::calculate_crc(&r[1..header + len], extra), "CRC differs from the mavlink crate's");
    assert_eq!(sum.to_le_bytes(), [r[header + len], r[header + len + 1]], "bad CRC in an emitted frame");
}

fn check_stats(stream: &[u8], d: &Decoded) {
    let s = d.stats;
    assert_eq!(s.frames as usize, d.frames.len(), "{s:?}");
    assert_eq!(s.bytes_in, stream.len() as u64, "{s:?}");
    // Every byte is in a frame, dropped, or kept for what may follow; at
    // most a frame's worth is kept.
    let in_frames: usize = d.frames.iter().map(Vec::len).sum();
    let kept = stream.len().checked_sub(in_frames + s.bytes_skipped as usize);
    assert!(
        kept.is_some_and(|k| k <= MAX_FRAME_LEN),
        "{s:?}: {in_frames} bytes in frames, {kept:?} kept of {} bytes",
        stream.len()
    );
    // The work: each start byte is a candidate once, checksummed at most
    // once over at most a frame's length.
    let starts = stream.iter().filter(|&&b| b == STX_V1 || b == STX_V2).count() as u64;
    assert!(s.bytes_checksummed <= starts * MAX_FRAME_LEN as u64, "{s:?}: {starts} start bytes");
}

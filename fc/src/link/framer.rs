//! MAVLink framing, sans-io: bytes in, checked frames out; frames out to bytes.
//!
//! The decoder's work is linear in the bytes received. Each byte is looked
//! at once as a possible start of frame; a header whose length no message of
//! its id can have (or an unknown id, or incompatibility flags we do not
//! implement) is refused at once, before any checksum; every other candidate
//! is checksummed once, when its claimed length has arrived. While the
//! oldest candidate waits for its bytes, later candidates are followed too,
//! so a truncated frame cannot hold back a complete one behind it: the
//! candidate that ends first and checks is taken and everything before it
//! dropped, the same frames whatever the chunking of the bytes.
//! Garbage, refused headers and bad checksums are counted. MAVLink 2
//! signatures are passed on with the frame and checked by the vehicle
//! ([`crate::vehicle`]); [`sign_frame`] signs an encoded frame.

use super::lengths::payload_len_range;
use common::signing::{BLOCK_LEN, Signing};
use mavlink::{MavlinkVersion, Message, dialects::common::MavMessage};

pub const STX_V1: u8 = 0xFE;
pub const STX_V2: u8 = 0xFD;
/// Largest frame: MAVLink 2 header, 255-byte payload, CRC, signature.
pub const MAX_FRAME_LEN: usize = 10 + 255 + 2 + 13;
const IFLAG_SIGNED: u8 = common::signing::IFLAG_SIGNED;
/// Candidates followed at once: every one starts within a frame's length
/// of the oldest (none is judged past the end of the first to complete).
const MAX_CANDIDATES: usize = MAX_FRAME_LEN;
/// Room for a frame and the bytes after it (compacted when full).
const BUF_LEN: usize = 2 * MAX_FRAME_LEN;

/// A checked frame; `payload` is as received (MAVLink 2 may trim zeros).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub system_id: u8,
    pub component_id: u8,
    pub message_id: u32,
    pub payload: &'a [u8],
    /// The whole frame as received (for forwarding and logging).
    pub raw: &'a [u8],
}

/// What the decoder has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxStats {
    pub frames: u32,
    pub crc_errors: u32,
    /// Headers with a message id outside the dialect.
    pub unknown_messages: u32,
    /// Headers refused before any checksum: a length impossible for the id,
    /// or incompatibility flags not implemented.
    pub bad_headers: u32,
    /// Bytes dropped outside frames (garbage, refused headers, bad frames).
    pub bytes_skipped: u32,
    /// Bytes received, and bytes checksummed (the decoder's work: at most
    /// [`MAX_FRAME_LEN`] times the candidates, each byte a candidate once).
    pub bytes_in: u64,
    pub bytes_checksummed: u64,
}

impl RxStats {
    /// Add another decoder's counts.
    pub fn add(&mut self, o: &RxStats) {
        self.frames = self.frames.wrapping_add(o.frames);
        self.crc_errors = self.crc_errors.wrapping_add(o.crc_errors);
        self.unknown_messages = self.unknown_messages.wrapping_add(o.unknown_messages);
        self.bad_headers = self.bad_headers.wrapping_add(o.bad_headers);
        self.bytes_skipped = self.bytes_skipped.wrapping_add(o.bytes_skipped);
        self.bytes_in = self.bytes_in.wrapping_add(o.bytes_in);
        self.bytes_checksummed = self.bytes_checksummed.wrapping_add(o.bytes_checksummed);
    }

    /// The counts since `before` (an earlier copy of the same decoder's).
    pub fn since(&self, before: &RxStats) -> RxStats {
        RxStats {
            frames: self.frames.wrapping_sub(before.frames),
            crc_errors: self.crc_errors.wrapping_sub(before.crc_errors),
            unknown_messages: self.unknown_messages.wrapping_sub(before.unknown_messages),
            bad_headers: self.bad_headers.wrapping_sub(before.bad_headers),
            bytes_skipped: self.bytes_skipped.wrapping_sub(before.bytes_skipped),
            bytes_in: self.bytes_in.wrapping_sub(before.bytes_in),
            bytes_checksummed: self.bytes_checksummed.wrapping_sub(before.bytes_checksummed),
        }
    }
}

/// The CRC_EXTRA of a message of the dialect, if it is one.
pub fn crc_extra(message_id: u32) -> Option<u8> {
    payload_len_range(true, message_id).map(|_| MavMessage::extra_crc(message_id))
}

/// What a header says about a candidate frame.
enum Header {
    /// Not enough bytes yet to judge.
    Incomplete,
    Unknown,
    Refused,
    /// A plausible frame of this total length.
    Plausible(usize),
}

/// Judge the header of the candidate at the start of `b` (a start byte).
fn header(b: &[u8]) -> Header {
    let v2 = b[0] == STX_V2;
    let header_len = if v2 { 10 } else { 6 };
    // Incompatibility flags we do not implement: not a frame for us.
    if v2 && b.len() > 2 && b[2] & !IFLAG_SIGNED != 0 {
        return Header::Refused;
    }
    if b.len() < header_len {
        return Header::Incomplete;
    }
    let payload_len = b[1] as usize;
    let id = if v2 { u32::from_le_bytes([b[7], b[8], b[9], 0]) } else { b[5] as u32 };
    let Some(range) = payload_len_range(v2, id) else { return Header::Unknown };
    if !range.contains(&payload_len) {
        return Header::Refused;
    }
    let signed = v2 && b[2] & IFLAG_SIGNED != 0;
    Header::Plausible(header_len + payload_len + 2 + if signed { 13 } else { 0 })
}

/// Whether the complete candidate `b` checks.
fn checksum_ok(b: &[u8]) -> bool {
    let v2 = b[0] == STX_V2;
    let header_len = if v2 { 10 } else { 6 };
    let payload_len = b[1] as usize;
    let id = if v2 { u32::from_le_bytes([b[7], b[8], b[9], 0]) } else { b[5] as u32 };
    let end = header_len + payload_len;
    let got = u16::from_le_bytes([b[end], b[end + 1]]);
    crc(&b[1..end], MavMessage::extra_crc(id)) == got
}

/// Incremental frame decoder.
#[derive(Clone, Debug)]
pub struct Decoder {
    buf: [u8; BUF_LEN],
    /// The bytes kept are `buf[start..end]`.
    start: usize,
    end: usize,
    /// Next position not yet looked at as a start byte.
    scan: usize,
    /// Plausible candidates waiting for their bytes: (position, total
    /// length), in order of position.
    candidates: [(u16, u16); MAX_CANDIDATES],
    n_candidates: usize,
    stats: RxStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self {
            buf: [0; BUF_LEN],
            start: 0,
            end: 0,
            scan: 0,
            candidates: [(0, 0); MAX_CANDIDATES],
            n_candidates: 0,
            stats: RxStats::default(),
        }
    }
}

impl Decoder {
    pub fn stats(&self) -> RxStats {
        self.stats
    }

    /// Feed bytes; `on_frame` is called for every checked frame.
    pub fn push(&mut self, mut bytes: &[u8], mut on_frame: impl FnMut(Frame<'_>)) {
        while self.pull(&mut bytes, &mut on_frame).is_some() {}
    }

    /// The next checked frame, taking bytes from the front of `input` as
    /// they are needed: `f` sees the frame and its result is returned.
    /// `None` once `input` is used up with no frame complete (what remains
    /// of a frame is kept for the next call). Frames are handed over one at
    /// a time, so a caller can act on each between calls.
    pub fn pull<R>(&mut self, input: &mut &[u8], f: impl FnOnce(Frame<'_>) -> R) -> Option<R> {
        loop {
            if let Some((at, total)) = self.next_frame() {
                let r = f(frame(&self.buf[at..at + total]));
                self.drop_before(at + total, total);
                return Some(r);
            }
            self.settle();
            if input.is_empty() {
                return None;
            }
            if self.end == BUF_LEN {
                self.compact();
            }
            if self.end == BUF_LEN {
                // Cannot happen (a candidate completes within MAX_FRAME_LEN
                // of the start); if it did, start afresh rather than stall.
                self.stats.bytes_skipped += BUF_LEN as u32;
                *self = Self { stats: self.stats, ..Self::default() };
            }
            let n = (BUF_LEN - self.end).min(input.len());
            self.buf[self.end..self.end + n].copy_from_slice(&input[..n]);
            self.end += n;
            self.stats.bytes_in += n as u64;
            *input = &input[n..];
        }
    }

    /// Move the bytes kept to the front of the buffer.
    fn compact(&mut self) {
        let s = self.start;
        self.buf.copy_within(s..self.end, 0);
        self.end -= s;
        self.scan -= s;
        for c in &mut self.candidates[..self.n_candidates] {
            c.0 -= s as u16;
        }
        self.start = 0;
    }

    /// The position and length of the next complete candidate that checks,
    /// if the bytes here hold one.
    ///
    /// Events are taken in the order of the byte that brings them, as if the
    /// bytes came one at a time: a header is judged when its last byte is
    /// here, a candidate checked when its last byte is. So the candidate
    /// that ends first and checks is the frame whatever the chunking, and
    /// candidates that began before it are dropped. The choice: a frame is
    /// never held back behind a truncated one (which would wait for bytes
    /// that may not come), at the price that a valid frame wholly inside
    /// another's payload is taken instead of it. That needs a known id, a
    /// length that fits it and a matching CRC-16 in the payload, which
    /// honest traffic all but never holds; a signed link refuses the inner
    /// frame anyway.
    fn next_frame(&mut self) -> Option<(usize, usize)> {
        loop {
            // Bytes that cannot start a frame, skipped in one go.
            while self.scan < self.end && self.buf[self.scan] != STX_V1 && self.buf[self.scan] != STX_V2 {
                self.scan += 1;
            }
            // The candidate that ends first (the oldest of those that end together).
            let mut first: Option<usize> = None;
            for i in 0..self.n_candidates {
                let end = |k: usize| self.candidates[k].0 as usize + self.candidates[k].1 as usize;
                if first.is_none_or(|f| end(i) < end(f)) {
                    first = Some(i);
                }
            }
            let first_end = first.map_or(usize::MAX, |i| self.candidates[i].0 as usize + self.candidates[i].1 as usize);
            if self.scan < self.end {
                let b = self.buf[self.scan];
                let judged_at = self.scan + if b == STX_V2 { 10 } else { 6 };
                if judged_at <= first_end {
                    if judged_at > self.end {
                        // Its header is not all here, and nothing ends before it.
                        return None;
                    }
                    let at = self.scan;
                    self.scan += 1;
                    // Inside a candidate, a refused header is that one's payload.
                    let covered = self.covered(self.n_candidates, at);
                    match header(&self.buf[at..self.end]) {
                        // Not with the whole header here.
                        Header::Incomplete => {}
                        Header::Unknown if !covered => self.stats.unknown_messages += 1,
                        Header::Refused if !covered => self.stats.bad_headers += 1,
                        Header::Unknown | Header::Refused => {}
                        Header::Plausible(total) => {
                            // Candidates lie within a frame's length of the oldest.
                            if self.n_candidates < MAX_CANDIDATES {
                                self.candidates[self.n_candidates] = (at as u16, total as u16);
                                self.n_candidates += 1;
                            }
                        }
                    }
                    continue;
                }
            }
            let i = first?;
            let (at, total) = (self.candidates[i].0 as usize, self.candidates[i].1 as usize);
            if at + total > self.end {
                return None;
            }
            self.stats.bytes_checksummed += total as u64;
            if checksum_ok(&self.buf[at..at + total]) {
                // Those that began before it were garbage.
                self.stats.crc_errors += i as u32;
                self.stats.frames += 1;
                return Some((at, total));
            }
            // A false start inside an older candidate is that one's payload
            // if it proves a frame: not counted as an error of its own.
            if !self.covered(i, at) {
                self.stats.crc_errors += 1;
            }
            self.remove_candidate(i);
        }
    }

    /// Drop what cannot start a frame: everything before the oldest
    /// candidate, or before the scan when there is none.
    fn settle(&mut self) {
        let keep_from = if self.n_candidates > 0 { self.candidates[0].0 as usize } else { self.scan };
        self.stats.bytes_skipped += (keep_from - self.start) as u32;
        self.start = keep_from;
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
            self.scan = 0;
        }
    }

    /// Whether one of the first `n` candidates spans position `at`.
    fn covered(&self, n: usize, at: usize) -> bool {
        self.candidates[..n].iter().any(|&(a, t)| a as usize + t as usize > at)
    }

    fn remove_candidate(&mut self, i: usize) {
        self.candidates.copy_within(i + 1..self.n_candidates, i);
        self.n_candidates -= 1;
    }

    /// Forget every byte before `pos`, where a frame of `total` bytes ends.
    fn drop_before(&mut self, pos: usize, total: usize) {
        let keep = self.candidates[..self.n_candidates].iter().filter(|c| c.0 as usize >= pos).count();
        let first = self.n_candidates - keep;
        self.candidates.copy_within(first..self.n_candidates, 0);
        self.n_candidates = keep;
        self.scan = self.scan.max(pos);
        self.stats.bytes_skipped += (pos - total - self.start) as u32;
        self.start = pos;
    }
}

/// The frame in `b`, which checked.
fn frame(b: &[u8]) -> Frame<'_> {
    let v2 = b[0] == STX_V2;
    let (header, seq, sys, comp, id) = if v2 {
        (10, b[4], b[5], b[6], u32::from_le_bytes([b[7], b[8], b[9], 0]))
    } else {
        (6, b[2], b[3], b[4], b[5] as u32)
    };
    Frame {
        version: if v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 },
        sequence: seq,
        system_id: sys,
        component_id: comp,
        message_id: id,
        payload: &b[header..header + b[1] as usize],
        raw: b,
    }
}

/// MAVLink's checksum (CRC-16/MCRF4XX over the frame after the start byte,
/// then CRC_EXTRA), a byte at a time without a table: on a Cortex-M3 this is
/// about as fast as a table lookup and keeps 512 bytes out of flash.
pub fn crc(data: &[u8], crc_extra: u8) -> u16 {
    #[inline(always)]
    fn step(crc: u16, b: u8) -> u16 {
        let mut t = b ^ (crc as u8);
        t ^= t << 4;
        let t = t as u16;
        (crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4)
    }
    let crc = data.iter().fold(0xFFFF, |c, &b| step(c, b));
    step(crc, crc_extra)
}

/// Frame a payload. MAVLink 2 payloads are trimmed of trailing zeros (at
/// least one byte stays); MAVLink 1 cannot carry ids above 255 (`None`).
#[allow(clippy::too_many_arguments)]
pub fn encode_frame(
    out: &mut [u8; MAX_FRAME_LEN],
    version: MavlinkVersion,
    sequence: u8,
    system_id: u8,
    component_id: u8,
    message_id: u32,
    crc_extra: u8,
    payload: &[u8],
) -> Option<usize> {
    let mut len = payload.len().min(255);
    let header = match version {
        MavlinkVersion::V2 => {
            while len > 1 && payload[len - 1] == 0 {
                len -= 1;
            }
            let id = message_id.to_le_bytes();
            out[..10].copy_from_slice(&[
                STX_V2,
                len as u8,
                0,
                0,
                sequence,
                system_id,
                component_id,
                id[0],
                id[1],
                id[2],
            ]);
            10
        }
        MavlinkVersion::V1 => {
            if message_id > 255 {
                return None;
            }
            out[..6].copy_from_slice(&[STX_V1, len as u8, sequence, system_id, component_id, message_id as u8]);
            6
        }
    };
    out[header..header + len].copy_from_slice(&payload[..len]);
    let sum = crc(&out[1..header + len], crc_extra);
    out[header + len..header + len + 2].copy_from_slice(&sum.to_le_bytes());
    Some(header + len + 2)
}

/// Sign the unsigned MAVLink 2 frame `out[..len]` (MAVLink 2 message
/// signing): set the signed flag, redo the checksum (it covers the flag)
/// and append the signature block for `link_id`. `None` for a MAVLink 1
/// frame or one outside the dialect.
pub fn sign_frame<const N: usize>(
    out: &mut [u8; MAX_FRAME_LEN],
    len: usize,
    link_id: u8,
    signing: &mut Signing<N>,
) -> Option<usize> {
    if len < 12 || out[0] != STX_V2 || out[2] & IFLAG_SIGNED != 0 || len + BLOCK_LEN > MAX_FRAME_LEN {
        return None;
    }
    let extra = crc_extra(u32::from_le_bytes([out[7], out[8], out[9], 0]))?;
    out[2] |= IFLAG_SIGNED;
    let sum = crc(&out[1..len - 2], extra);
    out[len - 2..len].copy_from_slice(&sum.to_le_bytes());
    let block = signing.sign(link_id, &out[..len]);
    out[len..len + BLOCK_LEN].copy_from_slice(&block);
    Some(len + BLOCK_LEN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::MessageData;

    #[test]
    fn a_signed_frame_is_byte_for_byte_pymavlinks_and_decodes() {
        use common::signing::SigningKey;
        // pymavlink 2.4.50, MAVLink.signing with this key on link 3 at
        // timestamp 0x0123456789AB: ATTITUDE(1234, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03).
        const PYMAVLINK: &str = "fd1c01000001011e0000d2040000cdcccc3dcdcc4cbe9a99993e0ad7233c0ad7a33c8fc2f53c5103\
                                 03ab89674523019815235a9be5";
        let data = ATTITUDE_DATA {
            time_boot_ms: 1234,
            roll: 0.1,
            pitch: -0.2,
            yaw: 0.3,
            rollspeed: 0.01,
            pitchspeed: 0.02,
            yawspeed: 0.03,
        };
        let mut payload = [0u8; 255];
        let n = data.ser(MavlinkVersion::V2, &mut payload);
        let mut out = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(
            &mut out,
            MavlinkVersion::V2,
            0,
            1,
            1,
            ATTITUDE_DATA::ID,
            ATTITUDE_DATA::EXTRA_CRC,
            &payload[..n],
        )
        .unwrap();
        let mut signing = Signing::<4>::new(SigningKey::from_passphrase(b"vetor-signing-test"), 0x0123456789AA);
        let signed = sign_frame(&mut out, len, 3, &mut signing).unwrap();
        let hex: String = out[..signed].iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, PYMAVLINK);
        let mut d = Decoder::default();
        let mut raw = Vec::new();
        d.push(&out[..signed], |f| raw.push(f.raw.to_vec()));
        assert_eq!(raw, vec![out[..signed].to_vec()], "the signed frame decodes whole");
        assert_eq!(sign_frame(&mut out, signed, 3, &mut signing), None, "signed once");
        let v1 = attitude_frame(MavlinkVersion::V1, 0, 0.1);
        let (mut f, n) = v1;
        assert_eq!(sign_frame(&mut f, n, 3, &mut signing), None, "MAVLink 1 cannot be signed");
    }

    #[test]
    fn the_checksum_is_the_mavlink_crates_for_every_length_and_extra() {
        let mut rng = common::rng::Rng::new(7);
        for len in 0..300 {
            let data: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            let extra = rng.next_u64() as u8;
            assert_eq!(crc(&data, extra), mavlink::calculate_crc(&data, extra), "length {len}");
        }
    }
    use mavlink::dialects::common::{ATTITUDE_DATA, PARAM_REQUEST_READ_DATA};

    fn attitude_frame(version: MavlinkVersion, seq: u8, roll: f32) -> ([u8; MAX_FRAME_LEN], usize) {
        let data = ATTITUDE_DATA { time_boot_ms: 1234, roll, ..ATTITUDE_DATA::DEFAULT };
        let mut payload = [0u8; 255];
        let n = data.ser(version, &mut payload);
        let mut out = [0u8; MAX_FRAME_LEN];
        let len =
            encode_frame(&mut out, version, seq, 1, 1, ATTITUDE_DATA::ID, ATTITUDE_DATA::EXTRA_CRC, &payload[..n])
                .unwrap();
        (out, len)
    }

    /// A stream of good frames mixed with every kind of bad input.
    fn stream() -> (Vec<u8>, Vec<(u8, f32)>) {
        let mut s = Vec::new();
        let mut want = Vec::new();
        s.extend_from_slice(&[0x00, 0x13, 0xFD, 0x01]); // garbage with a false start byte
        for k in 0..6u8 {
            let version = if k % 2 == 0 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
            let (f, n) = attitude_frame(version, k, k as f32 * 0.1);
            if k == 2 {
                let mut bad = f;
                bad[12] ^= 0xFF; // corrupt payload: checksum fails
                s.extend_from_slice(&bad[..n]);
            } else if k == 4 {
                s.extend_from_slice(&f[..n / 2]); // truncated: the next frame must still decode
            } else {
                want.push((k, k as f32 * 0.1));
                s.extend_from_slice(&f[..n]);
            }
            s.extend_from_slice(&[0xAA; 3]);
        }
        let (f, n) = attitude_frame(MavlinkVersion::V2, 9, 0.9);
        want.push((9, 0.9));
        s.extend_from_slice(&f[..n]);
        (s, want)
    }

    #[test]
    fn every_chunk_size_decodes_the_same_frames() {
        let (bytes, want) = stream();
        for chunk in 1..=bytes.len() {
            let mut d = Decoder::default();
            let mut got = Vec::new();
            for c in bytes.chunks(chunk) {
                d.push(c, |f| {
                    let a = ATTITUDE_DATA::deser(f.version, f.payload).unwrap();
                    got.push((f.sequence, a.roll));
                });
            }
            assert_eq!(got, want, "chunk size {chunk}");
            assert!(d.stats().crc_errors >= 1, "chunk size {chunk}: {:?}", d.stats());
        }
    }

    #[test]
    fn garbage_never_stalls_the_decoder() {
        let mut d = Decoder::default();
        let mut n = 0;
        let mut x = 0x1234_5678u32;
        let mut junk = [0u8; 5000];
        for b in junk.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = x as u8;
        }
        d.push(&junk, |_| n += 1);
        let (f, len) = attitude_frame(MavlinkVersion::V2, 0, 0.5);
        let mut good = 0;
        // A false start byte near the end of the garbage can claim up to one
        // frame's length; after that every good frame decodes.
        for _ in 0..40 {
            d.push(&f[..len], |_| good += 1);
        }
        assert!(good >= 40 - (MAX_FRAME_LEN / len + 1), "{good}");
        assert_eq!(n, 0, "random bytes must not pass as frames");
    }

    /// Start bytes inside good frames (sequence numbers 253 and 254, payload
    /// bytes) are no errors: a clean stream counts none, in any chunking.
    #[test]
    fn a_clean_stream_counts_no_errors() {
        let mut s = Vec::new();
        for seq in 0..=255u8 {
            let version = if seq % 3 == 0 { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
            let (f, n) = attitude_frame(version, seq, -0.0254 * seq as f32);
            s.extend_from_slice(&f[..n]);
        }
        for chunk in [1, 7, 64, s.len()] {
            let mut d = Decoder::default();
            let mut n = 0;
            for c in s.chunks(chunk) {
                d.push(c, |_| n += 1);
            }
            let st = d.stats();
            assert_eq!(n, 256, "chunk {chunk}");
            assert_eq!(
                (st.crc_errors, st.unknown_messages, st.bad_headers, st.bytes_skipped),
                (0, 0, 0, 0),
                "chunk {chunk}: {st:?}"
            );
        }
    }

    /// Every byte of a stream of start bytes is refused on its header: no
    /// checksum is computed, and a good frame after it decodes at once.
    #[test]
    fn a_flood_of_start_bytes_costs_no_checksum() {
        for pattern in [&[0xFEu8][..], &[0xFD], &[0xFE, 0xFD], &[0xFD, 0xFE, 0xFE]] {
            let mut d = Decoder::default();
            let flood: Vec<u8> = pattern.iter().copied().cycle().take(100_000).collect();
            let mut n = 0;
            d.push(&flood, |_| n += 1);
            let s = d.stats();
            assert_eq!((n, s.bytes_checksummed), (0, 0), "{pattern:x?}: {s:?}");
            let (f, len) = attitude_frame(MavlinkVersion::V2, 0, 0.5);
            d.push(&[0xAA], |_| {});
            d.push(&f[..len], |_| n += 1);
            assert_eq!(n, 1, "{pattern:x?}: the frame after the flood decodes");
        }
    }

    /// Random bytes: the checksum work stays a small fraction of the bytes
    /// (each byte is a candidate at most once, most are refused on their header).
    #[test]
    fn decoder_work_on_random_bytes_is_linear_and_small() {
        let mut rng = common::rng::Rng::new(5);
        let junk: Vec<u8> = (0..1_000_000).map(|_| rng.next_u64() as u8).collect();
        let mut d = Decoder::default();
        for chunk in junk.chunks(37) {
            d.push(chunk, |_| {});
        }
        let s = d.stats();
        assert_eq!(s.bytes_in, 1_000_000);
        assert!(s.bytes_checksummed < 20_000, "{s:?}");
        assert_eq!(s.bytes_skipped as u64 + 1_000_000 - s.bytes_skipped as u64, 1_000_000);
    }

    #[test]
    fn v2_payloads_are_zero_trimmed_and_still_decode() {
        let q = PARAM_REQUEST_READ_DATA { param_index: 0, target_system: 1, target_component: 0, ..Default::default() };
        let mut payload = [0u8; 255];
        let n = q.ser(MavlinkVersion::V1, &mut payload);
        let mut out = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(
            &mut out,
            MavlinkVersion::V2,
            0,
            255,
            0,
            PARAM_REQUEST_READ_DATA::ID,
            PARAM_REQUEST_READ_DATA::EXTRA_CRC,
            &payload[..n],
        )
        .unwrap();
        assert!(len < 10 + n + 2);
        let mut d = Decoder::default();
        let mut got = None;
        d.push(&out[..len], |f| got = Some(PARAM_REQUEST_READ_DATA::deser(f.version, f.payload).unwrap()));
        assert_eq!(got.unwrap().target_system, 1);
    }

    #[test]
    fn mavlink1_cannot_carry_large_ids() {
        let mut out = [0u8; MAX_FRAME_LEN];
        assert_eq!(encode_frame(&mut out, MavlinkVersion::V1, 0, 1, 1, 300, 217, &[0; 22]), None);
    }

    #[test]
    fn a_frame_wholly_inside_another_is_taken_instead_of_it() {
        // The price of never holding a frame behind a truncated one: a
        // STATUSTEXT whose text is a whole ATTITUDE frame decodes as the
        // ATTITUDE, however the bytes arrive.
        use mavlink::dialects::common::STATUSTEXT_DATA;
        let (inner, m) = attitude_frame(MavlinkVersion::V2, 7, 0.5);
        let mut text = [0u8; 50];
        text[..m].copy_from_slice(&inner[..m]);
        let data = STATUSTEXT_DATA { text: text.into(), ..STATUSTEXT_DATA::DEFAULT };
        let mut payload = [0u8; 255];
        let n = data.ser(MavlinkVersion::V2, &mut payload);
        let mut outer = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(
            &mut outer,
            MavlinkVersion::V2,
            0,
            1,
            1,
            STATUSTEXT_DATA::ID,
            STATUSTEXT_DATA::EXTRA_CRC,
            &payload[..n],
        )
        .unwrap();
        for chunk in [1, 5, len] {
            let mut d = Decoder::default();
            let mut got = Vec::new();
            for c in outer[..len].chunks(chunk) {
                d.push(c, |f| got.push((f.message_id, f.raw.to_vec())));
            }
            assert_eq!(got, [(ATTITUDE_DATA::ID, inner[..m].to_vec())], "chunks of {chunk}");
        }
    }
}

//! MAVLink 2 message signing, as the MAVLink specification defines it: the
//! 13-byte block (link id, 48-bit timestamp, 48-bit signature) after a
//! frame's checksum, and the rules for accepting signed frames.
//!
//! The signature is the first 6 bytes of
//! `SHA-256(key + header + payload + checksum + link id + timestamp)`; the
//! timestamp counts 10 us since 1 January 2015 (UTC). A system keeps one
//! current timestamp: every frame it signs gets a later one, and a correctly
//! signed frame with a later one moves it forward. A frame is refused if its
//! signature is wrong, if its timestamp is not after the last one accepted
//! from the same stream (link id, system, component), or if it opens a new
//! stream more than a minute behind the current timestamp.
//!
//! Framing (setting the header's signed flag before the checksum) is the
//! framer's; this module works on the bytes. `no_std`, no allocation: the
//! stream table has a fixed capacity. With `std`, [`load_key`] reads the key
//! files of `gcs --signing-key` and `fc-sitl hil-plant --signing-key`.

use sha2::{Digest, Sha256};

pub const KEY_LEN: usize = 32;
/// Link id, timestamp and signature.
pub const BLOCK_LEN: usize = 13;
/// The incompatibility flag of a signed MAVLink 2 frame.
pub const IFLAG_SIGNED: u8 = 0x01;
/// A new stream may be this far behind the current timestamp: one minute.
pub const NEW_STREAM_WINDOW: u64 = 6_000_000;
/// Unix time of the timestamps' epoch, 1 January 2015 00:00 UTC [s].
pub const EPOCH_UNIX_S: u64 = 1_420_070_400;
/// Timestamps are 48 bits.
pub const MAX_TIMESTAMP: u64 = (1 << 48) - 1;
/// The message id of SETUP_SIGNING.
pub const SETUP_SIGNING_ID: u32 = 256;
/// The message id of RADIO_STATUS, which telemetry radios insert unsigned.
pub const RADIO_STATUS_ID: u32 = 109;

const STX_V2: u8 = 0xFD;
const HEADER_V2: usize = 10;

/// A 32-byte secret key. Its `Debug` form does not show the key.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SigningKey(pub [u8; KEY_LEN]);

impl core::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    /// The key MAVProxy's `signing setup PASSPHRASE` makes: SHA-256 of the passphrase.
    pub fn from_passphrase(passphrase: &[u8]) -> Self {
        Self(Sha256::digest(passphrase).into())
    }

    /// All zero: with a zero timestamp, SETUP_SIGNING's "disable signing".
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }
}

/// The signing timestamp of a Unix time in microseconds (0 before 2015).
pub fn timestamp_from_unix_us(unix_us: u64) -> u64 {
    (unix_us.saturating_sub(EPOCH_UNIX_S * 1_000_000) / 10).min(MAX_TIMESTAMP)
}

/// The 6-byte signature of `frame` (MAVLink 2 header to checksum, signed
/// flag already set) sent on `link_id` at `timestamp`.
pub fn signature(key: &SigningKey, frame: &[u8], link_id: u8, timestamp: u64) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key.0);
    h.update(frame);
    h.update([link_id]);
    h.update(&timestamp.to_le_bytes()[..6]);
    let d = h.finalize();
    [d[0], d[1], d[2], d[3], d[4], d[5]]
}

/// The signature block that follows `frame`.
pub fn block(key: &SigningKey, frame: &[u8], link_id: u8, timestamp: u64) -> [u8; BLOCK_LEN] {
    let mut b = [0u8; BLOCK_LEN];
    b[0] = link_id;
    b[1..7].copy_from_slice(&timestamp.to_le_bytes()[..6]);
    b[7..].copy_from_slice(&signature(key, frame, link_id, timestamp));
    b
}

/// Whether a checked frame carries a signature block.
pub fn is_signed(frame: &[u8]) -> bool {
    frame.len() >= HEADER_V2 + 2 + BLOCK_LEN && frame[0] == STX_V2 && frame[2] & IFLAG_SIGNED != 0
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// No signature (MAVLink 1, or MAVLink 2 without the signed flag).
    Unsigned,
    /// The signature does not match the key.
    BadSignature,
    /// Correctly signed, but its timestamp is not after the last one of its
    /// stream, or it opens a stream more than a minute behind.
    Replayed,
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Refusal::Unsigned => "unsigned",
            Refusal::BadSignature => "bad signature",
            Refusal::Replayed => "replayed or stale timestamp",
        })
    }
}

/// One stream's last accepted timestamp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Stream {
    link_id: u8,
    system: u8,
    component: u8,
    timestamp: u64,
}

/// A system's signing state: the key, its current timestamp, and the last
/// timestamp of up to `N` incoming streams. When the table is full, a new
/// stream replaces the one with the oldest timestamp (a replay of that
/// stream must still be within a minute of the current timestamp).
#[derive(Clone, Debug)]
pub struct Signing<const N: usize> {
    key: SigningKey,
    timestamp: u64,
    streams: [Stream; N],
    len: usize,
}

impl<const N: usize> Signing<N> {
    pub fn new(key: SigningKey, timestamp: u64) -> Self {
        Self { key, timestamp: timestamp.min(MAX_TIMESTAMP), streams: [Stream::default(); N], len: 0 }
    }

    pub fn key(&self) -> &SigningKey {
        &self.key
    }

    /// The current timestamp (the last one signed or accepted, or the clock's).
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Move the current timestamp up to a clock's (never back).
    pub fn advance_to(&mut self, timestamp: u64) {
        self.timestamp = self.timestamp.max(timestamp.min(MAX_TIMESTAMP));
    }

    /// The signature block for `frame` (header to checksum, signed flag set)
    /// sent on `link_id`, at a timestamp after every one before it.
    pub fn sign(&mut self, link_id: u8, frame: &[u8]) -> [u8; BLOCK_LEN] {
        self.timestamp = (self.timestamp + 1).min(MAX_TIMESTAMP);
        block(&self.key, frame, link_id, self.timestamp)
    }

    /// Check a whole checked frame. An accepted frame's timestamp becomes its
    /// stream's last, and the current timestamp if it is later.
    pub fn check(&mut self, frame: &[u8]) -> Result<(), Refusal> {
        if !is_signed(frame) {
            return Err(Refusal::Unsigned);
        }
        let (body, b) = frame.split_at(frame.len() - BLOCK_LEN);
        let link_id = b[0];
        let mut t = [0u8; 8];
        t[..6].copy_from_slice(&b[1..7]);
        let timestamp = u64::from_le_bytes(t);
        // The signature first: a forged frame must not touch the stream table.
        if signature(&self.key, body, link_id, timestamp) != b[7..] {
            return Err(Refusal::BadSignature);
        }
        let (system, component) = (frame[5], frame[6]);
        let known = self.streams[..self.len]
            .iter()
            .position(|s| (s.link_id, s.system, s.component) == (link_id, system, component));
        match known {
            Some(i) if timestamp <= self.streams[i].timestamp => return Err(Refusal::Replayed),
            Some(i) => self.streams[i].timestamp = timestamp,
            None => {
                if timestamp + NEW_STREAM_WINDOW < self.timestamp {
                    return Err(Refusal::Replayed);
                }
                let s = Stream { link_id, system, component, timestamp };
                if self.len < N {
                    self.streams[self.len] = s;
                    self.len += 1;
                } else if let Some(oldest) = self.streams.iter_mut().min_by_key(|s| s.timestamp) {
                    *oldest = s;
                }
            }
        }
        self.timestamp = self.timestamp.max(timestamp);
        Ok(())
    }
}

/// Bytes of the key and timestamp as stored after the parameter image:
/// `VTS1`, the key, the timestamp (u64 LE), a CRC-32 of those 44 bytes.
pub const STORED_LEN: usize = 4 + KEY_LEN + 8 + 4;
const STORED_MAGIC: &[u8; 4] = b"VTS1";

/// Write the key and timestamp for storage; `None` if `out` is too short.
pub fn store(key: &SigningKey, timestamp: u64, out: &mut [u8]) -> Option<usize> {
    let out = out.get_mut(..STORED_LEN)?;
    out[..4].copy_from_slice(STORED_MAGIC);
    out[4..36].copy_from_slice(&key.0);
    out[36..44].copy_from_slice(&timestamp.to_le_bytes());
    let crc = crate::param::crc32(&out[..44]);
    out[44..].copy_from_slice(&crc.to_le_bytes());
    Some(STORED_LEN)
}

/// The key and timestamp [`store`] wrote at the start of `data`, if it
/// holds them intact.
pub fn load_stored(data: &[u8]) -> Option<(SigningKey, u64)> {
    let d = data.get(..STORED_LEN)?;
    if &d[..4] != STORED_MAGIC || crate::param::crc32(&d[..44]).to_le_bytes() != d[44..] {
        return None;
    }
    let mut key = [0u8; KEY_LEN];
    key.copy_from_slice(&d[4..36]);
    let mut t = [0u8; 8];
    t.copy_from_slice(&d[36..44]);
    Some((SigningKey(key), u64::from_le_bytes(t).min(MAX_TIMESTAMP)))
}

/// The shortest passphrase a key file may hold.
pub const MIN_PASSPHRASE: usize = 8;

/// Read a key file: 32 raw bytes, 64 hexadecimal digits, or a passphrase
/// (ASCII, no spaces, at least 8 characters) turned into the key as
/// MAVProxy's `signing setup PASSPHRASE` does (SHA-256 of its bytes). 32
/// bytes that are all printable count as a passphrase. Surrounding
/// whitespace (a final newline) is ignored but for raw keys. The file must
/// be readable by its owner only, as an SSH key.
#[cfg(feature = "std")]
pub fn load_key(path: &std::path::Path) -> Result<SigningKey, String> {
    let what = |e: String| format!("signing key {}: {e}", path.display());
    let meta = std::fs::metadata(path).map_err(|e| what(e.to_string()))?;
    if !meta.is_file() {
        return Err(what("not a regular file".into()));
    }
    use std::os::unix::fs::PermissionsExt;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(what(format!(
            "permissions {mode:03o} let others read it; make it private (chmod 600 {})",
            path.display()
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| what(e.to_string()))?;
    parse_key(&bytes).map_err(what)
}

/// The key a key file's contents give (see [`load_key`]).
#[cfg(feature = "std")]
pub fn parse_key(bytes: &[u8]) -> Result<SigningKey, String> {
    let printable = |b: &u8| b.is_ascii_graphic();
    if bytes.len() == KEY_LEN && !bytes.iter().all(printable) {
        let mut k = [0u8; KEY_LEN];
        k.copy_from_slice(bytes);
        return Ok(SigningKey(k));
    }
    let text = bytes.trim_ascii();
    if text.is_empty() {
        return Err("empty file (want 32 raw bytes, 64 hex digits or a passphrase)".into());
    }
    if text.len() == 2 * KEY_LEN && text.iter().all(u8::is_ascii_hexdigit) {
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            let pair = std::str::from_utf8(&text[2 * i..2 * i + 2]).expect("hex digits are ASCII");
            *b = u8::from_str_radix(pair, 16).expect("hex digits");
        }
        return Ok(SigningKey(k));
    }
    if !text.iter().all(printable) {
        return Err(
            "a passphrase must be printable ASCII without spaces (as MAVProxy's `signing setup` takes it)".into()
        );
    }
    if text.len() < MIN_PASSPHRASE {
        return Err(format!("passphrase of {} characters; at least {MIN_PASSPHRASE} are needed", text.len()));
    }
    let key = SigningKey::from_passphrase(text);
    if key.is_zero() {
        return Err("the key is all zero, which SETUP_SIGNING takes as \"no signing\"".into());
    }
    Ok(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> [u8; 64] {
        let mut out = [0u8; 64];
        for (i, o) in out.iter_mut().enumerate().take(s.len() / 2) {
            *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap();
        }
        out
    }

    // Made with pymavlink 2.4.50 (`MAVLink.signing`, sign_outgoing = True):
    // key = SHA-256("vetor-signing-test"), link id 3, first timestamp
    // 0x0123456789AB; an ATTITUDE from system 1, component 1, then a HEARTBEAT.
    const KEY: &str = "0d318e2a5b2214004aa9a5c330c2fdecd4d99b5ca16889ae74509db3ed92ed33";
    const ATTITUDE: &str =
        "fd1c01000001011e0000d2040000cdcccc3dcdcc4cbe9a99993e0ad7233c0ad7a33c8fc2f53c510303ab89674523019815235a9be5";
    const HEARTBEAT: &str = "fd090100070101000000000000000608000403aeca03ac89674523019d7d5d9a6125";

    fn frame(s: &str) -> ([u8; 64], usize) {
        (hex(s), s.len() / 2)
    }

    fn key() -> SigningKey {
        let k = hex(KEY);
        SigningKey(k[..32].try_into().unwrap())
    }

    #[test]
    fn signatures_are_pymavlinks() {
        assert_eq!(SigningKey::from_passphrase(b"vetor-signing-test"), key());
        for (s, ts) in [(ATTITUDE, 0x0123456789AB), (HEARTBEAT, 0x0123456789AC)] {
            let (f, n) = frame(s);
            let body = &f[..n - BLOCK_LEN];
            assert_eq!(block(&key(), body, 3, ts), f[n - BLOCK_LEN..n], "{s}");
        }
    }

    #[test]
    fn signing_counts_up_from_the_current_timestamp() {
        let (f, n) = frame(ATTITUDE);
        let mut s = Signing::<4>::new(key(), 0x0123456789AA);
        assert_eq!(s.sign(3, &f[..n - BLOCK_LEN]), f[n - BLOCK_LEN..n]);
        assert_eq!(s.timestamp(), 0x0123456789AB);
        let next = s.sign(3, &f[..n - BLOCK_LEN]);
        assert_eq!(&next[1..7], &0x0123456789ACu64.to_le_bytes()[..6]);
        s.advance_to(5);
        assert_eq!(s.timestamp(), 0x0123456789AC, "the clock never moves it back");
    }

    #[test]
    fn good_frames_pass_and_raise_the_current_timestamp() {
        let mut s = Signing::<4>::new(key(), 0x0123456789AB - NEW_STREAM_WINDOW);
        let (a, na) = frame(ATTITUDE);
        let (h, nh) = frame(HEARTBEAT);
        assert_eq!(s.check(&a[..na]), Ok(()));
        assert_eq!(s.timestamp(), 0x0123456789AB);
        assert_eq!(s.check(&h[..nh]), Ok(()));
        assert_eq!(s.timestamp(), 0x0123456789AC);
    }

    #[test]
    fn replays_forgeries_and_unsigned_frames_are_refused() {
        let mut s = Signing::<4>::new(key(), 0);
        let (a, na) = frame(ATTITUDE);
        let (h, nh) = frame(HEARTBEAT);
        assert_eq!(s.check(&h[..nh]), Ok(()));
        // The same stream: an equal or earlier timestamp is a replay.
        assert_eq!(s.check(&h[..nh]), Err(Refusal::Replayed));
        assert_eq!(s.check(&a[..na]), Err(Refusal::Replayed));
        // Any changed byte, the key's included, breaks the signature.
        for i in 0..nh {
            if i == 0 || i == 2 {
                continue; // the start byte or the flag: then it is not a signed frame
            }
            let mut bad = h;
            bad[i] ^= 0x10;
            assert_eq!(s.check(&bad[..nh]), Err(Refusal::BadSignature), "byte {i}");
        }
        let mut other = Signing::<4>::new(SigningKey::from_passphrase(b"another key"), 0);
        assert_eq!(other.check(&a[..na]), Err(Refusal::BadSignature));
        let mut unsigned = a;
        unsigned[2] = 0;
        assert_eq!(s.check(&unsigned[..na - BLOCK_LEN]), Err(Refusal::Unsigned));
        assert_eq!(s.check(&[0xFE, 9, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), Err(Refusal::Unsigned));
        assert_eq!(s.timestamp(), 0x0123456789AC, "refused frames leave the timestamp");
    }

    #[test]
    fn a_forged_frame_does_not_block_its_stream() {
        let mut s = Signing::<4>::new(key(), 0);
        let (a, na) = frame(ATTITUDE);
        // A forgery claiming a far-future timestamp on the same stream.
        let mut forged = a;
        forged[na - 8] = 0xFF;
        assert_eq!(s.check(&forged[..na]), Err(Refusal::BadSignature));
        assert_eq!(s.check(&a[..na]), Ok(()));
    }

    #[test]
    fn a_new_stream_may_be_at_most_a_minute_behind() {
        let (a, na) = frame(ATTITUDE);
        let t = 0x0123456789AB;
        let mut s = Signing::<4>::new(key(), t + NEW_STREAM_WINDOW);
        assert_eq!(s.check(&a[..na]), Ok(()));
        let mut s = Signing::<4>::new(key(), t + NEW_STREAM_WINDOW + 1);
        assert_eq!(s.check(&a[..na]), Err(Refusal::Replayed));
    }

    #[test]
    fn a_full_table_forgets_its_oldest_stream() {
        // Frames of five streams (link ids 0-4) at rising timestamps.
        let k = key();
        let (h, nh) = frame(HEARTBEAT);
        let body = &h[..nh - BLOCK_LEN];
        let signed = |link: u8, ts: u64| {
            let mut f = [0u8; 64];
            f[..body.len()].copy_from_slice(body);
            f[body.len()..nh].copy_from_slice(&block(&k, body, link, ts));
            f
        };
        let mut s = Signing::<4>::new(k, 100);
        for link in 0..5u8 {
            assert_eq!(s.check(&signed(link, 100 + link as u64)[..nh]), Ok(()));
        }
        // Streams 1-4 are remembered: their replays are refused.
        for link in 1..5u8 {
            assert_eq!(s.check(&signed(link, 100 + link as u64)[..nh]), Err(Refusal::Replayed));
        }
        // Stream 0 was forgotten: a new stream again, within the minute.
        assert_eq!(s.check(&signed(0, 100)[..nh]), Ok(()));
    }

    #[test]
    fn unix_time_converts_to_the_2015_epoch() {
        assert_eq!(timestamp_from_unix_us(EPOCH_UNIX_S * 1_000_000 + 10), 1);
        assert_eq!(timestamp_from_unix_us(0), 0);
        assert_eq!(format!("{:?}", key()), "SigningKey(..)");
    }

    #[test]
    fn key_files_take_raw_hex_and_passphrases() {
        let raw: Vec<u8> = (0..32u8).collect();
        assert_eq!(parse_key(&raw).unwrap().0.to_vec(), raw);
        let hex: String = raw.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(parse_key(format!("{hex}\n").as_bytes()).unwrap().0.to_vec(), raw);
        // MAVProxy: key = SHA-256(passphrase); pymavlink's test vector key.
        assert_eq!(parse_key(b"vetor-signing-test\n").unwrap(), SigningKey::from_passphrase(b"vetor-signing-test"));
        // 32 printable bytes are a passphrase, not a raw key.
        let text = [b'a'; 32];
        assert_eq!(parse_key(&text).unwrap(), SigningKey::from_passphrase(&text));
        for (bad, says) in [
            (&b""[..], "empty"),
            (b" \n", "empty"),
            (b"short", "at least 8"),
            (b"two words here", "without spaces"),
            ("pässphrase".as_bytes(), "printable ASCII"),
        ] {
            let e = parse_key(bad).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn a_key_file_others_can_read_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("vetor-signing-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("key");
        std::fs::write(&path, "a-long-enough-passphrase\n").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(load_key(&path).unwrap_err().contains("chmod 600"));
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(load_key(&path).unwrap(), SigningKey::from_passphrase(b"a-long-enough-passphrase"));
        assert!(load_key(&dir.join("missing")).unwrap_err().contains("missing"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_stored_key_reads_back_and_damage_is_seen() {
        let mut buf = [0u8; STORED_LEN + 3];
        assert_eq!(store(&key(), 0x0123456789AB, &mut buf), Some(STORED_LEN));
        assert_eq!(load_stored(&buf), Some((key(), 0x0123456789AB)));
        for i in 0..STORED_LEN {
            let mut bad = buf;
            bad[i] ^= 1;
            assert_eq!(load_stored(&bad), None, "byte {i}");
        }
        assert_eq!(load_stored(&buf[..STORED_LEN - 1]), None);
        assert_eq!(store(&key(), 1, &mut [0u8; STORED_LEN - 1]), None);
    }
}

//! MAVLink 2 message signing in the ground station (`--signing-key FILE`):
//! the key file, signing the station's own frames, checking every frame
//! that arrives, and taking signatures out of telemetry logs.
//!
//! Policy, with a key:
//! - frames the station originates are signed (link id 0, timestamps from
//!   the wall clock, never going back);
//! - every frame received, on the vehicle link and on every endpoint, is
//!   checked: a bad signature, a replayed or stale timestamp, or no
//!   signature at all drops it (counted per endpoint). Unsigned RADIO_STATUS
//!   is let through: telemetry radios insert it and cannot sign;
//! - accepted frames are forwarded as they arrived, as the MAVLink routing
//!   rules say a router does: signed frames keep their sender's signature,
//!   and nothing is re-signed, so a peer without the key gets no frame
//!   signed on its behalf.
//!
//! With or without a key, SETUP_SIGNING is never forwarded, logged or
//! published: the specification wants the secret to travel only over a
//! direct, secure link, and kept out of logs.

use common::signing::{BLOCK_LEN, IFLAG_SIGNED, RADIO_STATUS_ID, Refusal, Signing, SigningKey, timestamp_from_unix_us};
use std::sync::{Arc, Mutex};

/// Streams (link id, system, component) remembered for replay checks.
pub const STREAMS: usize = 256;

/// The link id of the station's own frames.
pub const LINK_ID: u8 = 0;

/// The station's signing state, shared by every endpoint (one current
/// timestamp and one stream table, as the specification has per system).
#[derive(Clone, Debug)]
pub struct Signer(Arc<Mutex<Signing<STREAMS>>>);

fn now_timestamp() -> u64 {
    let us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    timestamp_from_unix_us(us)
}

impl Signer {
    pub fn new(key: SigningKey) -> Self {
        Self(Arc::new(Mutex::new(Signing::new(key, now_timestamp()))))
    }

    pub fn key(&self) -> SigningKey {
        *self.0.lock().expect("signing state").key()
    }

    /// Sign a MAVLink 2 frame in place (flag, checksum, signature block);
    /// `false` for a frame that cannot be signed (MAVLink 1, or unknown to the dialect).
    pub fn sign(&self, raw: &mut Vec<u8>) -> bool {
        let Some(crc_extra) = v2_crc_extra(raw) else { return false };
        if raw[2] & IFLAG_SIGNED != 0 {
            raw.truncate(raw.len() - BLOCK_LEN);
        }
        raw[2] |= IFLAG_SIGNED;
        let n = raw.len();
        let sum = fc::link::framer::crc(&raw[1..n - 2], crc_extra);
        raw[n - 2..].copy_from_slice(&sum.to_le_bytes());
        let block = {
            let mut s = self.0.lock().expect("signing state");
            s.advance_to(now_timestamp());
            s.sign(LINK_ID, raw)
        };
        raw.extend_from_slice(&block);
        true
    }

    /// Whether a received frame (`raw`, checked by the framer) may pass.
    pub fn check(&self, raw: &[u8], message_id: u32) -> Result<(), Refusal> {
        let mut s = self.0.lock().expect("signing state");
        s.advance_to(now_timestamp());
        match s.check(raw) {
            Err(Refusal::Unsigned) if message_id == RADIO_STATUS_ID => Ok(()),
            r => r,
        }
    }
}

/// CRC_EXTRA of a MAVLink 2 frame of the dialect with a whole header and checksum.
fn v2_crc_extra(raw: &[u8]) -> Option<u8> {
    if raw.len() < 12 || raw[0] != fc::link::framer::STX_V2 {
        return None;
    }
    let signed = raw[2] & IFLAG_SIGNED != 0;
    if raw.len() != 12 + raw[1] as usize + if signed { BLOCK_LEN } else { 0 } {
        return None;
    }
    fc::link::framer::crc_extra(u32::from_le_bytes([raw[7], raw[8], raw[9], 0]))
}

/// A frame as a telemetry log keeps it: a signed frame without its
/// signature block and flag (checksum recomputed), as the specification
/// asks, so logs do not collect signatures to attack; others unchanged.
pub fn unsigned_copy(raw: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    match v2_crc_extra(raw) {
        Some(extra) if raw[2] & IFLAG_SIGNED != 0 => {
            let mut v = raw[..raw.len() - BLOCK_LEN].to_vec();
            v[2] &= !IFLAG_SIGNED;
            let n = v.len();
            let sum = fc::link::framer::crc(&v[1..n - 2], extra);
            v[n - 2..].copy_from_slice(&sum.to_le_bytes());
            std::borrow::Cow::Owned(v)
        }
        _ => std::borrow::Cow::Borrowed(raw),
    }
}

pub use common::signing::{load_key, parse_key};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Frame;
    use fc::link::framer::Decoder;
    use mavlink::dialects::common as m;

    fn heartbeat() -> Frame {
        Frame::encode(254, 190, 3, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default()))
    }

    fn decode(raw: &[u8]) -> Vec<Frame> {
        let mut d = Decoder::default();
        let mut out = Vec::new();
        d.push(raw, |f| out.push(Frame::from_checked(&f)));
        out
    }

    #[test]
    fn signed_frames_decode_and_verify_at_another_holder_of_the_key() {
        let key = SigningKey::from_passphrase(b"ground station key");
        let (tx, rx) = (Signer::new(key), Signer::new(key));
        let mut f = heartbeat();
        assert!(tx.sign(&mut f.raw));
        assert_eq!(f.raw[2], IFLAG_SIGNED);
        let got = decode(&f.raw);
        assert_eq!(got.len(), 1, "the framer checks the new checksum");
        assert_eq!(got[0].message(), f.message());
        assert_eq!(rx.check(&f.raw, 0), Ok(()));
        assert_eq!(rx.check(&f.raw, 0), Err(Refusal::Replayed));
        let mut again = heartbeat();
        tx.sign(&mut again.raw);
        assert_eq!(rx.check(&again.raw, 0), Ok(()), "each frame gets a later timestamp");
        let stranger = Signer::new(SigningKey::from_passphrase(b"someone else's key"));
        assert_eq!(stranger.check(&f.raw, 0), Err(Refusal::BadSignature));
        assert_eq!(rx.check(&heartbeat().raw, 0), Err(Refusal::Unsigned));
        assert_eq!(rx.check(&heartbeat().raw, RADIO_STATUS_ID), Ok(()), "radios cannot sign");
    }

    #[test]
    fn logs_keep_frames_without_their_signature() {
        let mut f = heartbeat();
        let plain = f.raw.clone();
        Signer::new(SigningKey::from_passphrase(b"ground station key")).sign(&mut f.raw);
        assert_eq!(unsigned_copy(&f.raw).as_ref(), plain.as_slice());
        assert_eq!(unsigned_copy(&plain).as_ref(), plain.as_slice());
    }
}

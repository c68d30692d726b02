//! MAVLink 2 message signing on the vehicle's links.
//!
//! SETUP_SIGNING is taken only from a [`Channel::Direct`] link (a serial
//! cable: the Due's USB port, `fc-sitl --mavlink serial:`), the secure link
//! the specification wants keys shared over, never from the network. With a
//! key, every frame sent is signed and every frame received must be
//! correctly signed, with a timestamp after its stream's last; the
//! exceptions are RADIO_STATUS (telemetry radios insert it and cannot sign)
//! and SETUP_SIGNING on the direct link, so that the cable can always set a
//! new key. The key and timestamp are stored after the parameters.

use super::framer::{Frame, MAX_FRAME_LEN, sign_frame};
use super::outbound::{Outbound, severity};
use super::outbox::Outbox;
use common::signing::{self, RADIO_STATUS_ID, Refusal, SETUP_SIGNING_ID, Signing, SigningKey};

/// Signed streams (sender, link id) remembered for replay checks.
pub const SIGNING_STREAMS: usize = 8;

/// The kind of link bytes arrive on, which decides where a signing key may be set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// A serial cable: SETUP_SIGNING is taken here.
    Direct,
    /// A network link (UDP), which others may reach: SETUP_SIGNING is refused.
    Network,
}

/// Frames refused under message signing since boot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SigningStats {
    pub unsigned: u32,
    pub bad_signature: u32,
    /// Correctly signed, but replayed or with a stale timestamp.
    pub replayed: u32,
    /// SETUP_SIGNING from a network link.
    pub setup_refused: u32,
}

impl SigningStats {
    pub fn total(&self) -> u32 {
        self.unsigned.wrapping_add(self.bad_signature).wrapping_add(self.replayed).wrapping_add(self.setup_refused)
    }
}

/// A key in use: its [`Signing`], and the local clock that moves its
/// timestamp (the timestamp at `at_us` of boot time).
#[derive(Clone, Debug)]
struct Keyed {
    signing: Signing<SIGNING_STREAMS>,
    clock: (u64, u64),
    /// Stored with the parameters (a key set by SETUP_SIGNING or loaded).
    persist: bool,
}

/// The links' signing state: off, or a key; and what it refused.
#[derive(Clone, Debug, Default)]
pub struct LinkSigning {
    key: Option<Keyed>,
    stats: SigningStats,
}

/// What a SETUP_SIGNING changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Setup {
    /// Refused (armed, or an ill-formed request): nothing changed.
    Refused,
    /// A new key or signing off: store it.
    Changed,
}

impl LinkSigning {
    /// Whether a checked frame from `channel` may be acted on (counting the refusals).
    pub fn admit(&mut self, channel: Channel, f: &Frame<'_>) -> bool {
        if f.message_id == SETUP_SIGNING_ID {
            // The key comes over the cable, signed or not (a lost key must
            // not lock the owner out); never from the network.
            if channel == Channel::Direct {
                return true;
            }
            self.stats.setup_refused += 1;
            return false;
        }
        let Some(k) = &mut self.key else { return true };
        match k.signing.check(f.raw) {
            Ok(()) => true,
            Err(Refusal::Unsigned) if f.message_id == RADIO_STATUS_ID => true,
            Err(r) => {
                match r {
                    Refusal::Unsigned => self.stats.unsigned += 1,
                    Refusal::BadSignature => self.stats.bad_signature += 1,
                    Refusal::Replayed => self.stats.replayed += 1,
                }
                false
            }
        }
    }

    pub fn is_on(&self) -> bool {
        self.key.is_some()
    }

    /// Whether the key is stored with the parameters.
    pub fn persists(&self) -> bool {
        self.key.as_ref().is_some_and(|k| k.persist)
    }

    pub fn timestamp(&self) -> Option<u64> {
        self.key.as_ref().map(|k| k.signing.timestamp())
    }

    pub fn stats(&self) -> SigningStats {
        self.stats
    }

    /// Move the timestamp to a clock's (10 us since 2015): never back.
    pub fn advance_to(&mut self, timestamp: u64) {
        if let Some(k) = &mut self.key {
            k.signing.advance_to(timestamp);
        }
    }

    /// Move the timestamp with the local clock at `now_us`.
    pub fn tick(&mut self, now_us: u64) {
        if let Some(k) = &mut self.key {
            let (t0, at_us) = k.clock;
            // A key's initial timestamp is the peer's to choose: never overflow on it.
            k.signing.advance_to(t0.saturating_add(now_us.saturating_sub(at_us) / 10));
        }
    }

    /// Sign with `key` from `timestamp` on; an all-zero key turns signing off.
    pub fn use_key(&mut self, key: SigningKey, timestamp: u64, persist: bool, now_us: u64) {
        self.key = (!key.is_zero()).then(|| Keyed {
            signing: Signing::new(key, timestamp),
            clock: (timestamp, now_us),
            persist,
        });
    }

    /// The key stored after the parameters (`stored` is what follows them);
    /// none, or a damaged one, leaves signing as it is.
    pub fn restore(&mut self, stored: &[u8], now_us: u64) -> bool {
        match signing::load_stored(stored) {
            Some((key, timestamp)) if !key.is_zero() => {
                self.use_key(key, timestamp, true, now_us);
                true
            }
            _ => false,
        }
    }

    /// SETUP_SIGNING (from the direct link): a new key, or signing off; never while armed.
    pub fn setup(
        &mut self,
        key: [u8; 32],
        initial_timestamp: u64,
        armed: bool,
        now_us: u64,
        out: &mut Outbox,
    ) -> Setup {
        let key = SigningKey(key);
        if armed {
            out.push(Outbound::status_text(severity::WARNING, "SETUP_SIGNING refused: armed"));
            return Setup::Refused;
        }
        if key.is_zero() {
            if initial_timestamp != 0 {
                out.push(Outbound::status_text(
                    severity::WARNING,
                    "SETUP_SIGNING: a zero key turns signing off only with timestamp 0",
                ));
                return Setup::Refused;
            }
            self.key = None;
            out.push(Outbound::status_text(severity::INFO, "Signing off"));
            return Setup::Changed;
        }
        // The timestamp never goes back, even with a new key.
        let t = initial_timestamp.max(self.timestamp().unwrap_or(0));
        self.use_key(key, t, true, now_us);
        out.push(Outbound::status_text(severity::INFO, "Signing on"));
        Setup::Changed
    }

    /// With a key, sign the `n`-byte frame in `out` (in place) for `link_id`.
    pub fn sign(&mut self, out: &mut [u8; MAX_FRAME_LEN], n: usize, link_id: u8) -> Option<usize> {
        match &mut self.key {
            Some(k) => sign_frame(out, n, link_id, &mut k.signing),
            None => Some(n),
        }
    }

    /// The stored key and timestamp (after the parameters), when it persists: bytes written.
    pub fn store(&self, buf: &mut [u8]) -> Option<usize> {
        match self.key.as_ref().filter(|k| k.persist) {
            Some(k) => signing::store(k.signing.key(), k.signing.timestamp(), buf),
            None => Some(0),
        }
    }
}

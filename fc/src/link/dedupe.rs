//! Network duplicates of commands and parameter writes, dropped.
//!
//! A lossy link (or two links to the same peer) can deliver a frame twice,
//! late: a second PARAM_SET of an older value after a newer one was
//! confirmed, an ARM after a DISARM. A sender's retry is a new frame with a
//! new sequence number; a duplicate repeats the sender, message, sequence
//! number and checksum. Those of the last [`WINDOW_US`] are remembered, for
//! the messages that change the vehicle's state.

use mavlink::MessageData;
use mavlink::dialects::common as m;

/// How long a command is remembered: longer than any link's delay, shorter
/// than a sender's sequence numbers take to come round at 100 frames a second.
pub const WINDOW_US: u64 = 2_000_000;
const ENTRIES: usize = 16;

/// Messages whose duplicates are dropped.
const STATEFUL: [u32; 3] = [m::PARAM_SET_DATA::ID, m::COMMAND_LONG_DATA::ID, m::COMMAND_INT_DATA::ID];

/// (system, component, message id, sequence, checksum, when).
type Seen = (u8, u8, u32, u8, u16, u64);

#[derive(Clone, Debug, Default)]
pub struct RecentCommands {
    seen: [Option<Seen>; ENTRIES],
    next: usize,
    /// Duplicates dropped since boot.
    pub dropped: u32,
}

impl RecentCommands {
    /// Whether this frame repeats one seen within the window (then it is
    /// dropped); a new one is remembered.
    pub fn repeat(&mut self, sys: u8, comp: u8, message_id: u32, seq: u8, checksum: u16, now_us: u64) -> bool {
        if !STATEFUL.contains(&message_id) {
            return false;
        }
        let dup = self.seen.iter().flatten().any(|&(s, c, id, q, crc, t)| {
            (s, c, id, q, crc) == (sys, comp, message_id, seq, checksum) && now_us.saturating_sub(t) < WINDOW_US
        });
        if dup {
            self.dropped = self.dropped.wrapping_add(1);
            return true;
        }
        self.seen[self.next] = Some((sys, comp, message_id, seq, checksum, now_us));
        self.next = (self.next + 1) % ENTRIES;
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeat_within_the_window_is_dropped_and_a_retry_is_not() {
        let mut r = RecentCommands::default();
        let set = m::PARAM_SET_DATA::ID;
        assert!(!r.repeat(255, 190, set, 7, 0xBEEF, 0));
        assert!(r.repeat(255, 190, set, 7, 0xBEEF, 500_000), "the same frame, late");
        assert!(!r.repeat(255, 190, set, 8, 0xBEEF, 600_000), "a retry has a new sequence number");
        assert!(!r.repeat(255, 0, set, 7, 0xBEEF, 600_000), "another sender");
        assert!(!r.repeat(255, 190, set, 7, 0x1234, 600_000), "other content");
        assert!(!r.repeat(255, 190, set, 7, 0xBEEF, 2_500_000), "past the window");
        let hb = m::HEARTBEAT_DATA::ID;
        assert!(!r.repeat(255, 190, hb, 1, 1, 0) && !r.repeat(255, 190, hb, 1, 1, 0), "streams are not filtered");
        assert_eq!(r.dropped, 1);
    }
}

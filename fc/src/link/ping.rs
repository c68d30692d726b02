//! The ping service: PING (the deprecated round-trip probe MAVProxy still
//! sends) and TIMESYNC requests answered with the vehicle's clock.

use super::inbound::Inbound;
use super::outbound::Outbound;

/// The answer to `msg` from `(sys, comp)` at `now_us`, if it is a ping or a
/// time-sync request (a TIMESYNC with tc1 set is an answer, not a request).
pub fn answer(msg: &Inbound, now_us: u64, sys: u8, comp: u8) -> Option<Outbound> {
    match *msg {
        Inbound::Ping { target, time_usec, seq } if target.system == 0 => {
            Some(Outbound::Ping { target_system: sys, target_component: comp, time_usec, seq })
        }
        Inbound::Timesync { tc1: 0, ts1 } => Some(Outbound::Timesync { tc1: (now_us * 1000) as i64, ts1 }),
        _ => None,
    }
}

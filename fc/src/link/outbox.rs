//! The vehicle's send queue: the messages its services queued, waiting for
//! the board to encode them for each link. A full queue drops what is
//! pushed and counts it (SYS_STATUS reports link drops; the loop never blocks).

use super::outbound::Outbound;
use crate::ring::Ring;

/// Messages held between two sends of the board.
pub const OUTBOX_LEN: usize = 64;

#[derive(Clone, Debug)]
pub struct Outbox {
    ring: Ring<Outbound, OUTBOX_LEN>,
    dropped: u32,
}

impl Default for Outbox {
    fn default() -> Self {
        Self { ring: Ring::new(Outbound::Heartbeat), dropped: 0 }
    }
}

impl Outbox {
    /// Queue `m`; a full queue drops it (counted).
    pub fn push(&mut self, m: Outbound) {
        if !self.ring.push(m) {
            self.dropped = self.dropped.wrapping_add(1);
        }
    }

    /// Queue a formatted STATUSTEXT.
    pub fn status(&mut self, severity: u8, args: core::fmt::Arguments<'_>) {
        self.push(Outbound::status_fmt(severity, args));
    }

    pub fn pop(&mut self) -> Option<Outbound> {
        self.ring.pop()
    }

    pub fn free(&self) -> usize {
        self.ring.free()
    }

    /// Messages the full queue refused since boot.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }
}

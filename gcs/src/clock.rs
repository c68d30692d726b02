//! The station's clock, handed to every part that reads time: monotonic
//! time from tokio's clock (which tests pause and advance), and wall time
//! derived from it, so that one paused test clock moves both.

use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::time::Instant;

#[derive(Clone, Copy, Debug)]
pub struct Clock {
    start: Instant,
    start_wall: SystemTime,
}

impl Clock {
    /// The system's clock, from now.
    pub fn system() -> Self {
        Self::starting_at(SystemTime::now())
    }

    /// A clock whose wall time reads `wall` now (a test's fixed epoch).
    pub fn starting_at(wall: SystemTime) -> Self {
        Self { start: Instant::now(), start_wall: wall }
    }

    pub fn now(&self) -> Instant {
        Instant::now()
    }

    pub fn wall(&self) -> SystemTime {
        self.start_wall + self.start.elapsed()
    }

    /// Wall time as seconds since the Unix epoch.
    pub fn unix_s(&self) -> f64 {
        unix_s(self.wall())
    }
}

/// `t` as seconds since the Unix epoch (0 before it).
pub fn unix_s(t: SystemTime) -> f64 {
    t.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO).as_secs_f64()
}

//! The commander: arming state, where setpoints come from, and failsafes.
//!
//! - [`arming`]: pre-arm checks that say which one failed, and the RC stick
//!   gesture;
//! - [`failsafe`]: RC loss, ground-station heartbeat loss and setpoint loss
//!   (level, descend, disarm), and the automatic disarms on the ground;
//! - [`rc`]: RC pulses to sticks.

pub mod arming;
pub mod failsafe;
pub mod rc;

/// Where the attitude setpoint comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Source {
    #[default]
    None,
    /// RC receiver or RC_CHANNELS_OVERRIDE.
    Rc,
    /// MANUAL_CONTROL from a ground station.
    Manual,
    /// SET_ATTITUDE_TARGET from a ground station or companion.
    Offboard,
}

impl Source {
    /// Whether the setpoints come over the ground link.
    pub fn from_ground_station(self) -> bool {
        matches!(self, Source::Manual | Source::Offboard)
    }
}

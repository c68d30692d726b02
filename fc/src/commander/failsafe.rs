//! Failsafes: what to do when the pilot's or the ground station's link is lost.
//!
//! The action is the same for every reason: level the vehicle, descend at a
//! thrust below hover, and disarm after the descent time; on the ground it
//! disarms at once. Also the automatic disarms of a vehicle that sits on the
//! ground armed ([`AutoDisarm`]).

use core::fmt;

/// Why the failsafe is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailsafeReason {
    RcLoss,
    GcsLoss,
    /// Ground-station setpoints (SET_ATTITUDE_TARGET, MANUAL_CONTROL)
    /// stopped, whether or not heartbeats continue.
    OffboardLoss,
    ImuFault,
    /// The pack below BAT_CRIT_V.
    BatteryCritical,
}

impl fmt::Display for FailsafeReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FailsafeReason::RcLoss => "Failsafe: RC lost; levelling, descending",
            FailsafeReason::GcsLoss => "Failsafe: ground station lost; level, descend",
            FailsafeReason::OffboardLoss => "Failsafe: setpoints lost; level, descend",
            FailsafeReason::ImuFault => "Failsafe: IMU fault, descending",
            FailsafeReason::BatteryCritical => "Failsafe: battery critical; level, descend",
        })
    }
}

/// Why the vehicle disarmed by itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutoDisarm {
    /// Armed on the ground and never took off (COM_DISARM_PRFLT).
    NoTakeoff,
    /// Landed after a flight (COM_DISARM_LAND).
    Landed,
    /// A failsafe acted while the vehicle was on the ground.
    FailsafeOnGround,
    /// The failsafe descent time (FS_DESC_TIME) ran out.
    DescentOver,
    /// The RC kill switch went to its upper position.
    KillSwitch,
}

impl fmt::Display for AutoDisarm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AutoDisarm::NoTakeoff => "Disarmed: no takeoff (COM_DISARM_PRFLT)",
            AutoDisarm::Landed => "Disarmed: landed (COM_DISARM_LAND)",
            AutoDisarm::FailsafeOnGround => "Disarmed: failsafe on the ground",
            AutoDisarm::DescentOver => "Disarmed: failsafe descent over",
            AutoDisarm::KillSwitch => "Disarmed: kill switch",
        })
    }
}

/// An active failsafe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Failsafe {
    pub reason: FailsafeReason,
    pub since_us: u64,
}

impl Failsafe {
    /// Whether the descent is over and the vehicle must disarm.
    pub fn descent_over(&self, now_us: u64, descent_s: f32) -> bool {
        now_us.saturating_sub(self.since_us) as f32 * 1e-6 >= descent_s
    }
}

/// Age in seconds of an event at `then_us`, or infinity if it never happened.
pub fn age_s(now_us: u64, then_us: Option<u64>) -> f32 {
    match then_us {
        Some(t) => now_us.saturating_sub(t) as f32 * 1e-6,
        None => f32::INFINITY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// STATUSTEXT carries 50 characters: every message fits whole.
    #[test]
    fn every_message_fits_a_statustext() {
        use core::fmt::Write as _;
        let mut texts = std::vec::Vec::new();
        for r in
            [FailsafeReason::RcLoss, FailsafeReason::GcsLoss, FailsafeReason::OffboardLoss, FailsafeReason::ImuFault]
        {
            let mut s = std::string::String::new();
            write!(s, "{r}").unwrap();
            texts.push(s);
        }
        for d in [AutoDisarm::NoTakeoff, AutoDisarm::Landed, AutoDisarm::FailsafeOnGround, AutoDisarm::DescentOver] {
            let mut s = std::string::String::new();
            write!(s, "{d}").unwrap();
            texts.push(s);
        }
        for t in texts {
            assert!(t.len() <= 50, "{t:?} is {} characters", t.len());
        }
    }
}

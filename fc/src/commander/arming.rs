//! Pre-arm checks and the RC arming gesture.

use core::fmt;

/// The first check that failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmRefusal {
    ImuUnhealthy,
    NotAligned,
    NotLevel,
    ThrottleHigh,
    NoLink,
    InFailsafe,
    KillSwitch,
    BatteryCritical,
    AlreadyArmed,
}

impl fmt::Display for ArmRefusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ArmRefusal::ImuUnhealthy => "Arming denied: IMU not healthy",
            ArmRefusal::NotAligned => "Arming denied: attitude estimate not aligned yet",
            ArmRefusal::NotLevel => "Arming denied: vehicle not level",
            ArmRefusal::ThrottleHigh => "Arming denied: throttle not low",
            ArmRefusal::NoLink => "Arming denied: no ground station or RC link",
            ArmRefusal::InFailsafe => "Arming denied: failsafe active",
            ArmRefusal::KillSwitch => "Arming denied: kill switch on",
            ArmRefusal::BatteryCritical => "Arming denied: battery critical",
            ArmRefusal::AlreadyArmed => "Already armed",
        })
    }
}

impl ArmRefusal {
    /// Whether the refusal may clear by itself (MAV_RESULT_TEMPORARILY_REJECTED).
    pub fn is_temporary(self) -> bool {
        matches!(self, ArmRefusal::NotAligned | ArmRefusal::ImuUnhealthy)
    }
}

/// What the checks look at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmInputs {
    pub imu_healthy: bool,
    pub aligned: bool,
    pub tilt_rad: f32,
    pub max_tilt_rad: f32,
    pub thrust: f32,
    pub max_thrust: f32,
    pub link_up: bool,
    pub failsafe: bool,
    /// The RC kill switch is in its upper position.
    pub kill_switch: bool,
    pub battery_critical: bool,
}

/// Run the checks in order; the first failure is reported.
pub fn check(i: &ArmInputs) -> Result<(), ArmRefusal> {
    if !i.imu_healthy {
        return Err(ArmRefusal::ImuUnhealthy);
    }
    if !i.aligned {
        return Err(ArmRefusal::NotAligned);
    }
    if !(i.tilt_rad <= i.max_tilt_rad) {
        return Err(ArmRefusal::NotLevel);
    }
    if !(i.thrust <= i.max_thrust) {
        return Err(ArmRefusal::ThrottleHigh);
    }
    if !i.link_up {
        return Err(ArmRefusal::NoLink);
    }
    if i.failsafe {
        return Err(ArmRefusal::InFailsafe);
    }
    if i.kill_switch {
        return Err(ArmRefusal::KillSwitch);
    }
    if i.battery_critical {
        return Err(ArmRefusal::BatteryCritical);
    }
    Ok(())
}

/// Throttle low and yaw fully right held for a second arms; yaw fully left
/// disarms (as on PX4 and ArduPilot). Timed on the vehicle's clock from the
/// RC frames the commander takes, at most one per sample, so frames sent
/// faster than real time cannot shorten it.
#[derive(Clone, Copy, Debug, Default)]
pub struct StickGesture {
    /// Direction held (1 arm, -1 disarm) and since when.
    held: Option<(i8, u64)>,
    last_us: Option<u64>,
    fired: bool,
}

/// What a gesture asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gesture {
    Arm,
    Disarm,
}

pub const GESTURE_HOLD_US: u64 = 1_000_000;

impl StickGesture {
    /// `throttle` 0..1, `yaw` -1..1, of the RC frame taken at `now_us`. A
    /// gap of more than `max_gap_us` between frames (RC loss) restarts it.
    pub fn update(&mut self, throttle: f32, yaw: f32, now_us: u64, max_gap_us: u64) -> Option<Gesture> {
        let dir = if throttle < 0.05 && yaw > 0.9 {
            1
        } else if throttle < 0.05 && yaw < -0.9 {
            -1
        } else {
            0
        };
        let gap = self.last_us.is_none_or(|t| now_us.saturating_sub(t) > max_gap_us);
        self.last_us = Some(now_us);
        match self.held {
            _ if dir == 0 => self.held = None,
            Some((d, _)) if d == dir && !gap => {}
            _ => {
                self.held = Some((dir, now_us));
                self.fired = false;
            }
        }
        let (d, since) = self.held?;
        if self.fired || now_us.saturating_sub(since) < GESTURE_HOLD_US {
            return None;
        }
        self.fired = true;
        Some(if d > 0 { Gesture::Arm } else { Gesture::Disarm })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gesture_needs_the_throttle_below_five_percent_and_the_yaw_past_ninety() {
        // Held 1 s at 100 Hz with the sticks at (throttle, yaw).
        let fires = |throttle: f32, yaw: f32| {
            let mut g = StickGesture::default();
            (0..=100).filter_map(|k| g.update(throttle, yaw, k * 10_000, 100_000)).next()
        };
        assert_eq!(fires(0.049, 0.91), Some(Gesture::Arm));
        assert_eq!(fires(0.049, -0.91), Some(Gesture::Disarm));
        assert_eq!(fires(0.05, 0.91), None, "5 % of throttle is not low");
        assert_eq!(fires(0.05, -0.91), None);
        assert_eq!(fires(0.0, 0.9), None, "90 % of yaw is not past 90 %");
        assert_eq!(fires(0.0, -0.9), None);
    }

    fn ok() -> ArmInputs {
        ArmInputs {
            imu_healthy: true,
            aligned: true,
            tilt_rad: 0.01,
            max_tilt_rad: 0.17,
            thrust: 0.0,
            max_thrust: 0.1,
            link_up: true,
            failsafe: false,
            kill_switch: false,
            battery_critical: false,
        }
    }

    #[test]
    fn each_failed_check_is_named() {
        assert_eq!(check(&ok()), Ok(()));
        assert_eq!(check(&ArmInputs { tilt_rad: 0.5, ..ok() }), Err(ArmRefusal::NotLevel));
        assert_eq!(check(&ArmInputs { thrust: 0.5, ..ok() }), Err(ArmRefusal::ThrottleHigh));
        assert_eq!(check(&ArmInputs { link_up: false, ..ok() }), Err(ArmRefusal::NoLink));
        assert_eq!(check(&ArmInputs { aligned: false, ..ok() }), Err(ArmRefusal::NotAligned));
        assert_eq!(check(&ArmInputs { tilt_rad: f32::NAN, ..ok() }), Err(ArmRefusal::NotLevel));
        assert_eq!(check(&ArmInputs { imu_healthy: false, ..ok() }), Err(ArmRefusal::ImuUnhealthy));
        // The core holds a failsafe only while armed (disarming ends it), so
        // it never reaches this check with one; the check stands on its own.
        let in_failsafe = check(&ArmInputs { failsafe: true, ..ok() });
        assert_eq!(in_failsafe, Err(ArmRefusal::InFailsafe));
        assert_eq!(std::format!("{}", ArmRefusal::InFailsafe), "Arming denied: failsafe active");
        assert!(!ArmRefusal::InFailsafe.is_temporary(), "DENIED, not TEMPORARILY_REJECTED");
        assert_eq!(check(&ArmInputs { kill_switch: true, ..ok() }), Err(ArmRefusal::KillSwitch));
    }

    const GAP: u64 = 500_000;

    #[test]
    fn gesture_needs_a_full_second_and_fires_once() {
        let mut g = StickGesture::default();
        let mut fired = 0;
        for k in 0..300u64 {
            if let Some(x) = g.update(0.0, 1.0, k * 10_000, GAP) {
                assert_eq!(x, Gesture::Arm);
                assert_eq!(k, 100, "fires after exactly 1 s of vehicle time");
                fired += 1;
            }
        }
        assert_eq!(fired, 1);
        assert_eq!(g.update(0.5, 1.0, 3_000_000, GAP), None, "throttle up cancels");
    }

    #[test]
    fn gesture_counts_time_not_frames() {
        let mut g = StickGesture::default();
        // Many frames at the same instant are one moment of holding.
        for _ in 0..1000 {
            assert_eq!(g.update(0.0, 1.0, 5_000, GAP), None);
        }
        assert_eq!(g.update(0.0, 1.0, 1_004_000, GAP), None, "a gap longer than the RC timeout restarts it");
        assert_eq!(g.update(0.0, -1.0, 1_010_000, GAP), None, "the other direction restarts it");
        let mut t = 1_010_000;
        let mut got = None;
        while got.is_none() && t < 3_000_000 {
            t += 10_000;
            got = g.update(0.0, -1.0, t, GAP);
        }
        assert_eq!((got, t), (Some(Gesture::Disarm), 2_010_000));
    }
}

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
    Ok(())
}

/// Throttle low and yaw fully right held for a second arms; yaw fully left
/// disarms (as on PX4 and ArduPilot).
#[derive(Clone, Copy, Debug, Default)]
pub struct StickGesture {
    held_s: f32,
    direction: i8,
}

/// What a gesture asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gesture {
    Arm,
    Disarm,
}

pub const GESTURE_HOLD_S: f32 = 1.0;

impl StickGesture {
    /// `throttle` 0..1, `yaw` -1..1, once per sample.
    pub fn update(&mut self, throttle: f32, yaw: f32, dt: f32) -> Option<Gesture> {
        let dir = if throttle < 0.05 && yaw > 0.9 {
            1
        } else if throttle < 0.05 && yaw < -0.9 {
            -1
        } else {
            0
        };
        if dir != self.direction {
            self.direction = dir;
            self.held_s = 0.0;
            return None;
        }
        if dir == 0 {
            return None;
        }
        self.held_s += dt;
        if self.held_s >= GESTURE_HOLD_S && self.held_s - dt < GESTURE_HOLD_S {
            return Some(if dir > 0 { Gesture::Arm } else { Gesture::Disarm });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    }

    #[test]
    fn gesture_needs_a_full_second_and_fires_once() {
        let mut g = StickGesture::default();
        let mut fired = 0;
        for k in 0..300 {
            if let Some(x) = g.update(0.0, 1.0, 0.01) {
                assert_eq!(x, Gesture::Arm);
                assert!(k >= 99);
                fired += 1;
            }
        }
        assert_eq!(fired, 1);
        assert_eq!(g.update(0.5, 1.0, 0.01), None, "throttle up cancels");
    }
}

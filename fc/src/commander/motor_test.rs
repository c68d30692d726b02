//! MAV_CMD_DO_MOTOR_TEST: one ESC at a chosen pulse for a bounded time,
//! only while disarmed (a motor's direction, or a thrust stand's table of
//! pulse, thrust and torque as the thesis's Figs 9-10). Arming ends it, as
//! does its timeout or a test at zero throttle; nothing else drives a motor
//! of a disarmed vehicle.

/// The longest test [s]: a thrust stand's reading settles in a few seconds,
/// and a link lost mid-test leaves the motor spinning no longer than this.
pub const MAX_DURATION_S: f32 = 10.0;
/// The ESC pulse range [us] (a stopped motor at the low end).
pub const PULSE_MIN_US: f32 = 1000.0;
pub const PULSE_MAX_US: f32 = 2000.0;

/// MOTOR_TEST_THROTTLE_TYPE values.
const THROTTLE_PERCENT: f32 = 0.0;
const THROTTLE_PWM: f32 = 1.0;

/// A test in progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MotorTest {
    /// 0-based ESC index.
    pub motor: usize,
    pub pulse_us: u16,
    pub until_us: u64,
}

/// Why a motor test was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotorTestRefusal {
    Armed,
    NoSuchMotor,
    /// Percent outside 0..=100, a pulse outside 1000..=2000 us, or a
    /// throttle type other than percent or pulse (pilot, compass).
    Throttle,
    Duration,
    /// More than one motor in sequence.
    Count,
}

impl MotorTestRefusal {
    /// For STATUSTEXT (at most 50 characters).
    pub fn text(self) -> &'static str {
        match self {
            MotorTestRefusal::Armed => "Motor test refused: armed",
            MotorTestRefusal::NoSuchMotor => "Motor test refused: motor is 1 to 4",
            MotorTestRefusal::Throttle => "Motor test refused: 0-100 % or 1000-2000 us only",
            MotorTestRefusal::Duration => "Motor test refused: timeout above 0, at most 10 s",
            MotorTestRefusal::Count => "Motor test refused: one motor at a time",
        }
    }
}

/// A test from MAV_CMD_DO_MOTOR_TEST's parameters (`p[0]` motor 1-based,
/// `p[1]` throttle type, `p[2]` throttle, `p[3]` timeout s, `p[4]` motor
/// count, 0 or 1), or `Ok(None)` for a test at zero throttle: a stop.
pub fn request(now_us: u64, armed: bool, motors: usize, p: [f32; 7]) -> Result<Option<MotorTest>, MotorTestRefusal> {
    if armed {
        return Err(MotorTestRefusal::Armed);
    }
    let motor = p[0];
    if !(motor >= 1.0 && motor <= motors as f32 && motor == (motor as u32) as f32) {
        return Err(MotorTestRefusal::NoSuchMotor);
    }
    let pulse = match p[1] {
        THROTTLE_PERCENT if (0.0..=100.0).contains(&p[2]) => PULSE_MIN_US + p[2] * 10.0,
        THROTTLE_PWM if (PULSE_MIN_US..=PULSE_MAX_US).contains(&p[2]) => p[2],
        _ => return Err(MotorTestRefusal::Throttle),
    };
    if !(p[4] == 0.0 || p[4] == 1.0) {
        return Err(MotorTestRefusal::Count);
    }
    if pulse <= PULSE_MIN_US {
        return Ok(None);
    }
    if !(p[3] > 0.0 && p[3] <= MAX_DURATION_S) {
        return Err(MotorTestRefusal::Duration);
    }
    Ok(Some(MotorTest { motor: motor as usize - 1, pulse_us: pulse as u16, until_us: now_us + (p[3] * 1e6) as u64 }))
}

impl MotorTest {
    /// The disarmed vehicle's pulses with this test's motor at its pulse,
    /// or `None` once the test is over (armed, or its time is up).
    pub fn drive(&self, now_us: u64, armed: bool, mut pulses: [u16; 4]) -> Option<[u16; 4]> {
        if armed || now_us >= self.until_us {
            return None;
        }
        pulses[self.motor] = self.pulse_us;
        Some(pulses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(motor: f32, kind: f32, value: f32, timeout: f32) -> [f32; 7] {
        [motor, kind, value, timeout, 0.0, 0.0, 0.0]
    }

    #[test]
    fn one_motor_spins_for_its_time_and_only_while_disarmed() {
        let t = request(1_000_000, false, 4, p(2.0, 0.0, 30.0, 2.0)).unwrap().unwrap();
        assert_eq!(t, MotorTest { motor: 1, pulse_us: 1300, until_us: 3_000_000 });
        assert_eq!(t.drive(2_000_000, false, [1000; 4]), Some([1000, 1300, 1000, 1000]));
        assert_eq!(t.drive(3_000_000, false, [1000; 4]), None, "time is up");
        assert_eq!(t.drive(2_000_000, true, [1200; 4]), None, "arming ends it");
        let pwm = request(0, false, 4, p(4.0, 1.0, 1650.0, 10.0)).unwrap().unwrap();
        assert_eq!((pwm.motor, pwm.pulse_us), (3, 1650));
        // Zero throttle stops a test.
        assert_eq!(request(0, false, 4, p(1.0, 0.0, 0.0, 0.0)), Ok(None));
    }

    #[test]
    fn every_unsafe_or_malformed_request_is_refused_with_its_reason() {
        use MotorTestRefusal::*;
        let cases = [
            (true, p(1.0, 0.0, 10.0, 1.0), Armed),
            (false, p(0.0, 0.0, 10.0, 1.0), NoSuchMotor),
            (false, p(5.0, 0.0, 10.0, 1.0), NoSuchMotor),
            (false, p(1.5, 0.0, 10.0, 1.0), NoSuchMotor),
            (false, p(f32::NAN, 0.0, 10.0, 1.0), NoSuchMotor),
            (false, p(1.0, 0.0, 101.0, 1.0), Throttle),
            (false, p(1.0, 0.0, f32::INFINITY, 1.0), Throttle),
            (false, p(1.0, 1.0, 2100.0, 1.0), Throttle),
            (false, p(1.0, 2.0, 10.0, 1.0), Throttle),
            (false, p(1.0, 0.0, 10.0, 0.0), Duration),
            (false, p(1.0, 0.0, 10.0, 11.0), Duration),
            (false, p(1.0, 0.0, 10.0, f32::NAN), Duration),
            (false, [1.0, 0.0, 10.0, 1.0, 4.0, 0.0, 0.0], Count),
        ];
        for (armed, params, why) in cases {
            assert_eq!(request(0, armed, 4, params), Err(why), "{params:?}");
            assert!(why.text().len() <= 50);
        }
    }
}

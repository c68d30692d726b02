//! RC pulses to sticks: the calibration (RC_MIN_US, RC_MAX_US, RC_DZ_US)
//! applied to one channel.
//!
//! Calibrations are checked across parameters before they are accepted
//! ([`common::param::check_consistency`]): each half of the stick travel is
//! at least [`common::param::RC_MIN_TRAVEL_US`] wider than the dead band, so
//! the divisions here never see zero or a negative span.

/// Pulses outside this range are no pulse (a receiver's failsafe or noise).
pub const VALID_PULSE_US: core::ops::RangeInclusive<f32> = 800.0..=2200.0;

/// One calibration for every channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RcCalibration {
    pub min_us: f32,
    pub max_us: f32,
    pub deadband_us: f32,
}

impl RcCalibration {
    /// A centred stick (roll, pitch, yaw): -1..1, 0 inside the dead band.
    pub fn stick(&self, pulse_us: f32) -> f32 {
        let mid = 0.5 * (self.min_us + self.max_us);
        let d = pulse_us - mid;
        let d = if d.abs() <= self.deadband_us { 0.0 } else { d - self.deadband_us * d.signum() };
        (d / (0.5 * (self.max_us - self.min_us) - self.deadband_us)).clamp(-1.0, 1.0)
    }

    /// The throttle: 0 at the minimum, 1 at the maximum.
    pub fn throttle(&self, pulse_us: f32) -> f32 {
        ((pulse_us - self.min_us) / (self.max_us - self.min_us)).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::param::{self as p, ParamSet, check_consistency};
    use common::rng::Rng;

    fn calibration(ps: &ParamSet) -> RcCalibration {
        RcCalibration { min_us: ps.f32(p::RC_MIN_US), max_us: ps.f32(p::RC_MAX_US), deadband_us: ps.f32(p::RC_DZ_US) }
    }

    /// Every calibration the parameter checks accept, drawn at random and at
    /// the corners of the ranges; every pulse from 800 to 2200 us.
    #[test]
    fn every_accepted_calibration_gives_finite_sticks_of_the_right_sign() {
        let mut rng = Rng::new(11);
        let mut accepted = 0;
        let mut cases: Vec<(f32, f32, f32)> = Vec::new();
        for min in [800.0, 1000.0, 1450.0, 1500.0] {
            for max in [1500.0, 1550.0, 2000.0, 2200.0] {
                for dz in [0.0, 10.0, 100.0] {
                    cases.push((min, max, dz));
                }
            }
        }
        for _ in 0..2000 {
            let r = |rng: &mut Rng, lo: f32, hi: f32| lo + (hi - lo) * (rng.next_u64() % 10_000) as f32 / 10_000.0;
            cases.push((r(&mut rng, 800.0, 1500.0), r(&mut rng, 1500.0, 2200.0), r(&mut rng, 0.0, 100.0)));
        }
        for (min, max, dz) in cases {
            let mut ps = ParamSet::default();
            let set = ps.set(p::RC_MIN_US, min).and(ps.set(p::RC_MAX_US, max)).and(ps.set(p::RC_DZ_US, dz));
            if set.is_err() || check_consistency(&ps).is_err() {
                continue;
            }
            accepted += 1;
            let cal = calibration(&ps);
            let mid = 0.5 * (min + max);
            let mut last_throttle = 0.0;
            for pulse in 800..=2200 {
                let pulse = pulse as f32;
                let (s, t) = (cal.stick(pulse), cal.throttle(pulse));
                assert!(s.is_finite() && t.is_finite(), "{cal:?} at {pulse}");
                assert!((-1.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
                // A hundredth of a microsecond either side of the dead band's
                // edge is left to rounding.
                let off = pulse - mid;
                if off > dz + 0.01 {
                    assert!(s > 0.0, "{cal:?}: {pulse} us above centre must be positive, got {s}");
                } else if off < -dz - 0.01 {
                    assert!(s < 0.0, "{cal:?}: {pulse} us below centre must be negative, got {s}");
                } else if off.abs() < dz - 0.01 {
                    assert_eq!(s, 0.0, "{cal:?}: {pulse} us is in the dead band");
                } else {
                    assert!(s.abs() < 1e-3, "{cal:?}: {pulse} us is at the dead band's edge, got {s}");
                }
                assert!(t >= last_throttle, "throttle rises with the pulse");
                last_throttle = t;
            }
            assert_eq!(cal.throttle(min), 0.0);
            assert_eq!(cal.throttle(max), 1.0);
            assert!(cal.stick(max) > 0.9999 && cal.stick(min) < -0.9999, "{cal:?}: full travel at the ends");
        }
        assert!(accepted > 1000, "the test must cover many calibrations: {accepted}");
    }

    /// The calibrations of the reported problems are refused before use.
    #[test]
    fn degenerate_and_reversing_calibrations_are_refused() {
        for (min, max, dz) in [(1500.0, 1500.0, 10.0), (1450.0, 1550.0, 100.0), (1450.0, 1550.0, 0.0)] {
            let mut ps = ParamSet::default();
            ps.set(p::RC_MIN_US, min).unwrap();
            ps.set(p::RC_MAX_US, max).unwrap();
            ps.set(p::RC_DZ_US, dz).unwrap();
            assert!(check_consistency(&ps).is_err(), "{min} {max} {dz} must be refused");
        }
        let mut ps = ParamSet::default();
        ps.set(p::RC_MAP_THR, 4.0).unwrap();
        assert!(check_consistency(&ps).is_err(), "throttle and yaw on one channel");
    }
}

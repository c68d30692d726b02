//! Stability margins of one axis's sampled loop, as it flies (a design-time
//! analysis: host only, `std`): the state
//! feedback `u = -[K_angle K_rate] [angle, rate]` on the axis held over
//! each sample ([`super::predict::axis_zoh`]: the double integrator behind
//! the motors' first-order lag), with one sample of computation delay (the
//! input computed from sample k acts from sample k+1). The loop is broken
//! at the controller's output, `L(z) = z^-1 K (zI - Ad)^-1 Bd`, and read on
//! the unit circle up to the Nyquist frequency:
//! - gain margin: how much the loop gain may grow before the loop
//!   oscillates, `1 / |L|` where the phase crosses -180 deg above the gain
//!   crossover (the loop is type 2: its phase starts at -180 deg, so a gain
//!   *decrease* cannot destabilise a phase-lead design);
//! - phase margin: `180 deg + arg L` where `|L| = 1`;
//! - delay margin: the further pure delay the loop takes, phase margin over
//!   the crossover frequency.
//!
//! The robust LQR also feeds back the applied input from the vehicle's
//! model of the motors, `M(z) = m1 / (z - m0)` on its own commands: that
//! loop is inside the controller, so `L(z) = z^-1 (k0 X0 + k1 X1) / (1 + k2 M(z))`.

use super::DesignError;
use super::predict::{AxisPlant, axis_zoh};
use crate::matrix::Mat;
use nalgebra::{Complex, ComplexField, Matrix3, Vector3};

/// The margins of one axis; `None` where the loop has no such crossing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    pub gain_margin_db: Option<f64>,
    pub phase_crossover_rad_s: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub gain_crossover_rad_s: Option<f64>,
    pub delay_margin_s: Option<f64>,
}

/// Frequencies read, log-spaced from [`LOWEST_RAD_S`] to just below Nyquist.
const POINTS: usize = 4000;
const LOWEST_RAD_S: f64 = 1e-2;

/// A law as the margins see it: gains on `[angle, rate]` and, for the
/// robust LQR, on the modelled applied input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopLaw {
    pub k: [f64; 3],
    /// `[m0, m1]` of the vehicle's motor model (unused when `k[2] = 0`).
    pub model: [f64; 2],
}

impl From<[f64; 2]> for LoopLaw {
    fn from(k: [f64; 2]) -> Self {
        Self { k: [k[0], k[1], 0.0], model: [0.0; 2] }
    }
}

/// `L(e^{j w Ts})` of `law` on `plant`.
pub fn loop_at(plant: AxisPlant, law: impl Into<LoopLaw>, w_rad_s: f64) -> Result<Complex<f64>, DesignError> {
    let (ad, bd) = axis_zoh(plant)?;
    loop_on(&ad, &bd, plant.sample_time_s, law.into(), w_rad_s)
}

/// `L(e^{j w Ts})` of `law` on the held axis `(ad, bd)`.
fn loop_on(
    ad: &Mat<f64, 3, 3>,
    bd: &Mat<f64, 3, 1>,
    sample_time_s: f64,
    law: LoopLaw,
    w_rad_s: f64,
) -> Result<Complex<f64>, DesignError> {
    let (s, c) = (w_rad_s * sample_time_s).sin_cos();
    let z = Complex::new(c, s);
    let m = Matrix3::from_fn(|i, j| {
        let a = Complex::new(-ad[(i, j)], 0.0);
        if i == j { a + z } else { a }
    });
    let b = Vector3::from_fn(|i, _| Complex::new(bd[(i, 0)], 0.0));
    let x = m.lu().solve(&b).ok_or(DesignError::Singular("zI - Ad on the unit circle"))?;
    let k = law.k;
    let inner = Complex::new(1.0, 0.0) + Complex::new(k[2] * law.model[1], 0.0) / (z - law.model[0]);
    Ok((x[0] * k[0] + x[1] * k[1]) / (z * inner))
}

/// The margins of `law` on `plant`.
pub fn margins(plant: AxisPlant, law: impl Into<LoopLaw>) -> Result<Margins, DesignError> {
    let law = law.into();
    if !(law.k.iter().chain(&law.model).all(|v| v.is_finite()) && plant.sample_time_s > 0.0) {
        return Err(DesignError::InvalidInput("gains must be finite and the sample time positive"));
    }
    // The held axis once; only the point on the unit circle changes.
    let (ad, bd) = axis_zoh(plant)?;
    let nyquist = core::f64::consts::PI / plant.sample_time_s;
    let ratio = (0.999 * nyquist / LOWEST_RAD_S).ln() / (POINTS - 1) as f64;
    let mut pts = Vec::with_capacity(POINTS);
    let mut unwrapped: Option<f64> = None;
    for i in 0..POINTS {
        let w = LOWEST_RAD_S * (ratio * i as f64).exp();
        let l = loop_on(&ad, &bd, plant.sample_time_s, law, w)?;
        let arg = l.argument();
        // Continuous phase, started on the branch (-2 pi, 0]: a type-2 loop starts near -pi.
        let phase = match unwrapped {
            None if arg > 0.0 => arg - 2.0 * core::f64::consts::PI,
            None => arg,
            Some(prev) => {
                prev + (arg - prev + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI)
                    - core::f64::consts::PI
            }
        };
        unwrapped = Some(phase);
        pts.push((w, l.modulus(), phase));
    }
    // Where a quantity crosses a level between two points, interpolated in log w.
    let cross = |f: &dyn Fn(&(f64, f64, f64)) -> f64, level: f64, from: usize| {
        (from.max(1)..pts.len()).find_map(|i| {
            let (a, b) = (f(&pts[i - 1]) - level, f(&pts[i]) - level);
            (a > 0.0 && b <= 0.0).then(|| {
                let t = a / (a - b);
                let (wa, wb) = (pts[i - 1].0, pts[i].0);
                let w = (wa.ln() + t * (wb.ln() - wa.ln())).exp();
                (i, w, t)
            })
        })
    };
    let lerp = |i: usize, t: f64, which: usize| {
        let (a, b) = (&pts[i - 1], &pts[i]);
        let (va, vb) = if which == 1 { (a.1, b.1) } else { (a.2, b.2) };
        va + t * (vb - va)
    };
    let gain = cross(&|p| p.1.ln(), 0.0, 1);
    let (phase_margin_deg, gain_crossover_rad_s, delay_margin_s) = match gain {
        Some((i, w, t)) => {
            let pm = lerp(i, t, 2) + core::f64::consts::PI;
            (Some(pm.to_degrees()), Some(w), Some(pm / w))
        }
        None => (None, None, None),
    };
    let after = gain.map_or(1, |g| g.0);
    let phase = cross(&|p| p.2, -core::f64::consts::PI, after);
    let (gain_margin_db, phase_crossover_rad_s) = match phase {
        Some((i, w, t)) => (Some(-20.0 * lerp(i, t, 1).log10()), Some(w)),
        None => (None, None),
    };
    Ok(Margins { gain_margin_db, phase_crossover_rad_s, phase_margin_deg, gain_crossover_rad_s, delay_margin_s })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::Airframe;
    use crate::design::attitude::{AttitudeParams, Axis, THESIS_POLES, pole_placement};

    fn roll() -> (AxisPlant, [f64; 2]) {
        let af = Airframe::quad_plus();
        let ap = AttitudeParams::<f64>::from_airframe(&af);
        let d = pole_placement(&ap, THESIS_POLES).unwrap();
        let plant = AxisPlant {
            input_gain: ap.input_gain(Axis::Roll),
            sample_time_s: af.sample_time_s,
            motor_lag_s: af.motor_time_constant_s,
        };
        (plant, [d[0].k_discrete[(0, 0)], d[0].k_discrete[(0, 1)]])
    }

    /// The peak |angle| over the last fifth of a 20 s flight from a small
    /// roll, with the gains scaled by `scale` and one sample of delay.
    fn last_swing(plant: AxisPlant, k: [f64; 2], scale: f64) -> f64 {
        let (ad, bd) = axis_zoh(plant).unwrap();
        let (mut x, mut applied) = ([0.01, 0.0, 0.0], 0.0);
        let n = (20.0 / plant.sample_time_s) as usize;
        let mut peak = 0.0f64;
        for i in 0..n {
            let u = -scale * (k[0] * x[0] + k[1] * x[1]);
            x = core::array::from_fn(|r| (0..3).map(|c| ad[(r, c)] * x[c]).sum::<f64>() + bd[(r, 0)] * applied);
            applied = u;
            if i > n * 4 / 5 {
                peak = peak.max(x[0].abs());
            }
        }
        peak
    }

    #[test]
    fn raised_past_its_gain_margin_the_roll_loop_oscillates_and_below_it_settles() {
        let (plant, k) = roll();
        let m = margins(plant, k).unwrap();
        let gm = 10f64.powf(m.gain_margin_db.unwrap() / 20.0);
        assert!(gm > 1.5, "{m:?}");
        assert!(last_swing(plant, k, 0.9 * gm) < 1e-4, "below the margin the roll dies out");
        assert!(last_swing(plant, k, 1.1 * gm) > 0.01, "past the margin the roll grows");
        // A sound design: tens of degrees of phase, crossover below Nyquist, a delay margin of samples.
        let pm = m.phase_margin_deg.unwrap();
        assert!((20.0..90.0).contains(&pm), "{m:?}");
        assert!(m.gain_crossover_rad_s.unwrap() < m.phase_crossover_rad_s.unwrap());
        assert!((m.delay_margin_s.unwrap() - pm.to_radians() / m.gain_crossover_rad_s.unwrap()).abs() < 1e-12);
    }

    #[test]
    fn the_robust_lqr_keeps_more_phase_and_delay_margin_than_the_lqr_on_every_axis() {
        use crate::design::attitude::{LqrWeights, lqr_design, robust_lqr_design};
        let af = Airframe::quad_plus();
        let ap = AttitudeParams::<f64>::from_airframe(&af);
        let w = LqrWeights::thesis();
        let (lqr, robust) = (lqr_design(&ap, w).unwrap(), robust_lqr_design(&ap, w, 0.0).unwrap());
        for (l, r) in lqr.iter().zip(&robust) {
            let plant = AxisPlant {
                input_gain: ap.input_gain(l.axis),
                sample_time_s: af.sample_time_s,
                motor_lag_s: af.motor_time_constant_s,
            };
            let ml = margins(plant, [l.k_discrete[(0, 0)], l.k_discrete[(0, 1)]]).unwrap();
            let mr = margins(plant, LoopLaw { k: r.k, model: r.model }).unwrap();
            let (pl, pr) = (ml.phase_margin_deg.unwrap(), mr.phase_margin_deg.unwrap());
            let (dl, dr) = (ml.delay_margin_s.unwrap(), mr.delay_margin_s.unwrap());
            assert!(pr > pl + 10.0 && dr > 1.4 * dl, "{:?}: LQR {ml:?}, robust {mr:?}", l.axis);
            assert!(mr.gain_margin_db.unwrap() > ml.gain_margin_db.unwrap(), "{:?}", l.axis);
        }
    }

    #[test]
    fn more_motor_lag_leaves_less_margin() {
        let (plant, k) = roll();
        let slow = AxisPlant { motor_lag_s: 2.0 * plant.motor_lag_s, ..plant };
        let (a, b) = (margins(plant, k).unwrap(), margins(slow, k).unwrap());
        assert!(b.phase_margin_deg.unwrap() < a.phase_margin_deg.unwrap(), "{a:?} {b:?}");
        assert!(b.gain_margin_db.unwrap() < a.gain_margin_db.unwrap(), "{a:?} {b:?}");
        assert!(margins(plant, [f64::NAN, 1.0]).is_err());
    }
}

//! Stability margins of one axis's sampled loop, as it flies (a design-time
//! analysis: host only, `std`): the state
//! feedback `u = -[K_angle K_rate] [angle, rate]` on the axis held over
//! each sample ([`super::predict::axis_zoh`]: the double integrator behind
//! the motors' first-order lag), with one sample of computation delay (the
//! input computed from sample k acts from sample k+1). The loop is broken
//! at the controller's output, `L(z) = z^-1 K (zI - Ad)^-1 Bd`, and read on
//! the unit circle up to the Nyquist frequency:
//! - gain margin: how much the loop gain may grow before the loop
//!   oscillates, `1 / |L|` where `L` crosses the negative real axis inside
//!   the unit circle (the nearest such crossing); a loop whose phase starts
//!   below -180 deg also has a gain-reduction margin, where it crosses
//!   outside;
//! - phase margin: the nearest phase change that brings `L` onto -1 where
//!   `|L| = 1` (signed: negative where a phase *lead* would, at a crossover
//!   of a conditionally stable multivariable loop);
//! - delay margin: the least further pure delay that does it, the phase lag
//!   to -180 deg over the crossover frequency, at any crossover.
//!
//! The robust LQR also feeds back the applied input from the vehicle's
//! model of the motors, `M(z) = m1 / (z - m0)` on its own commands: that
//! loop is inside the controller, so `L(z) = z^-1 (k0 X0 + k1 X1) / (1 + k2 M(z))`.
//! The cascaded PID is a law of `z` on the same two states:
//! `L(z) = z^-1 (C_angle(z) X0 + C_rate(z) X1)`, its integrator on the rate
//! making the loop type 3: its phase starts near -270 deg, so a gain
//! *decrease* past the gain-reduction margin destabilises it too.
//!
//! A multivariable design (the tilt quad's scheduled LQR, four rotor inputs)
//! is read loop at a time ([`channel_margins`]): the loop broken at one
//! rotor's command with the other three closed, `1 + L_j = 1 / [(I + T)^-1]_jj`
//! where `T(z) = z^-1 K (zI - A_d)^-1 B_d` is the return ratio broken at
//! every input.

use super::DesignError;
use super::predict::{AxisPlant, Law, axis_zoh};
use crate::matrix::Mat;
use nalgebra::{Complex, ComplexField, Matrix3, Matrix4, Vector3};

/// The margins of one loop; `None` where the loop has no such crossing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    pub gain_margin_db: Option<f64>,
    pub phase_crossover_rad_s: Option<f64>,
    /// How far the loop gain may fall [dB, negative] before a loop whose
    /// phase starts below -180 deg (an integrator on the rate) oscillates.
    pub gain_reduction_margin_db: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub gain_crossover_rad_s: Option<f64>,
    pub delay_margin_s: Option<f64>,
}

/// Frequencies read, log-spaced from [`LOWEST_RAD_S`] to just below Nyquist.
const POINTS: usize = 4000;
const LOWEST_RAD_S: f64 = 1e-2;

impl From<[f64; 2]> for Law {
    fn from(k: [f64; 2]) -> Self {
        Law::StateFeedback { k }
    }
}

/// `L(e^{j w Ts})` of `law` on `plant`.
pub fn loop_at(plant: AxisPlant, law: impl Into<Law>, w_rad_s: f64) -> Result<Complex<f64>, DesignError> {
    let (ad, bd) = axis_zoh(plant)?;
    loop_on(&ad, &bd, plant.sample_time_s, law.into(), w_rad_s)
}

/// The unit-circle point of `w_rad_s` at sample time `ts`.
fn unit_z(w_rad_s: f64, ts: f64) -> Complex<f64> {
    let (s, c) = (w_rad_s * ts).sin_cos();
    Complex::new(c, s)
}

/// `L(e^{j w Ts})` of `law` on the held axis `(ad, bd)`.
fn loop_on(
    ad: &Mat<f64, 3, 3>,
    bd: &Mat<f64, 3, 1>,
    sample_time_s: f64,
    law: Law,
    w_rad_s: f64,
) -> Result<Complex<f64>, DesignError> {
    let z = unit_z(w_rad_s, sample_time_s);
    let m = Matrix3::from_fn(|i, j| {
        let a = Complex::new(-ad[(i, j)], 0.0);
        if i == j { a + z } else { a }
    });
    let b = Vector3::from_fn(|i, _| Complex::new(bd[(i, 0)], 0.0));
    let x = m.lu().solve(&b).ok_or(DesignError::Singular("zI - Ad on the unit circle"))?;
    let one = Complex::new(1.0, 0.0);
    // The law as `u = -(C_angle X0 + C_rate X1) / inner`.
    let (c_angle, c_rate, inner) = match law {
        Law::StateFeedback { k } => (Complex::from(k[0]), Complex::from(k[1]), one),
        // The vehicle's model of its motors is the design's: the held lag.
        Law::Actuated { k } => (Complex::from(k[0]), Complex::from(k[1]), one + k[2] * bd[(2, 0)] / (z - ad[(2, 2)])),
        Law::CascadedPid { angle_p, rate_p, rate_i, rate_d, input_per_accel } => {
            let dt = sample_time_s;
            let pi = rate_p + rate_i * dt * z / (z - one);
            (input_per_accel * angle_p * pi, input_per_accel * (pi + rate_d * (one - one / z) / dt), one)
        }
    };
    Ok((x[0] * c_angle + x[1] * c_rate) / (z * inner))
}

/// The margins of `law` on `plant`.
pub fn margins(plant: AxisPlant, law: impl Into<Law>) -> Result<Margins, DesignError> {
    let law = law.into();
    let gains: &[f64] = match &law {
        Law::StateFeedback { k } => k,
        Law::Actuated { k } => k,
        Law::CascadedPid { angle_p, rate_p, rate_i, rate_d, input_per_accel } => {
            &[*angle_p, *rate_p, *rate_i, *rate_d, *input_per_accel]
        }
    };
    if !(gains.iter().all(|v| v.is_finite()) && plant.sample_time_s > 0.0) {
        return Err(DesignError::InvalidInput("gains must be finite and the sample time positive"));
    }
    // The held axis once; only the point on the unit circle changes.
    let (ad, bd) = axis_zoh(plant)?;
    read_margins(plant.sample_time_s, |w| loop_on(&ad, &bd, plant.sample_time_s, law, w))
}

/// Loop-at-a-time margins of the state feedback `u = -K x` on the sampled
/// model `x+ = A_d x + B_d u` with one sample of computation delay on every
/// input: one [`Margins`] per input, the others closed.
pub fn channel_margins<const N: usize>(
    ad: &Mat<f64, N, N>,
    bd: &Mat<f64, N, 4>,
    k: &Mat<f64, 4, N>,
    sample_time_s: f64,
) -> Result<[Margins; 4], DesignError> {
    if !(ad.is_finite() && bd.is_finite() && k.is_finite() && sample_time_s > 0.0) {
        return Err(DesignError::InvalidInput("the model and gains must be finite and the sample time positive"));
    }
    let c = |v: f64| Complex::new(v, 0.0);
    // The return difference's inverse at `w`, `(I + T)^-1`.
    let inverse = |w: f64| -> Result<Matrix4<Complex<f64>>, DesignError> {
        let z = unit_z(w, sample_time_s);
        let m: [[Complex<f64>; N]; N] =
            core::array::from_fn(|i| core::array::from_fn(|j| if i == j { z - ad[(i, j)] } else { c(-ad[(i, j)]) }));
        let b: [[Complex<f64>; 4]; N] = core::array::from_fn(|i| core::array::from_fn(|j| c(bd[(i, j)])));
        let x = solve(m, b).ok_or(DesignError::Singular("zI - Ad on the unit circle"))?;
        let t = Matrix4::from_fn(|i, j| (0..N).map(|r| x[r][j] * k[(i, r)]).sum::<Complex<f64>>() / z);
        (Matrix4::identity() + t).try_inverse().ok_or(DesignError::Singular("I + T on the unit circle"))
    };
    let mut out = [None; 4];
    for (j, slot) in out.iter_mut().enumerate() {
        *slot = Some(read_margins(sample_time_s, |w| Ok(Complex::new(1.0, 0.0) / inverse(w)?[(j, j)] - c(1.0)))?);
    }
    Ok(out.map(|m| m.expect("every channel read")))
}

/// `M X = B` by Gaussian elimination with partial pivoting; `None` when
/// `M` is singular.
fn solve<const N: usize, const R: usize>(
    mut m: [[Complex<f64>; N]; N],
    mut b: [[Complex<f64>; R]; N],
) -> Option<[[Complex<f64>; R]; N]> {
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| m[i][col].norm_sqr().total_cmp(&m[j][col].norm_sqr()))?;
        if m[pivot][col].norm_sqr() == 0.0 {
            return None;
        }
        m.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..N {
            let f = m[row][col] / m[col][col];
            for j in col..N {
                let v = m[col][j];
                m[row][j] -= f * v;
            }
            for j in 0..R {
                let v = b[col][j];
                b[row][j] -= f * v;
            }
        }
    }
    for col in (0..N).rev() {
        for j in 0..R {
            let above: Complex<f64> = (col + 1..N).map(|i| m[col][i] * b[i][j]).sum();
            b[col][j] = (b[col][j] - above) / m[col][col];
        }
    }
    Some(b)
}

/// Read the margins of the loop `l(w)` over the unit circle up to Nyquist,
/// as `allmargin` reads them: at every gain crossover (`|L| = 1`) the
/// phase margin (the nearest, signed) and the delay that would bring `L`
/// onto -1 there (the least); at every phase crossover (`L` real and
/// negative) the gain margin, upward where `|L| < 1`, downward where
/// `|L| > 1` (the nearest of each).
fn read_margins(
    sample_time_s: f64,
    l: impl Fn(f64) -> Result<Complex<f64>, DesignError>,
) -> Result<Margins, DesignError> {
    use core::f64::consts::PI;
    let nyquist = PI / sample_time_s;
    let ratio = (0.999 * nyquist / LOWEST_RAD_S).ln() / (POINTS - 1) as f64;
    let mut pts: Vec<(f64, Complex<f64>)> = Vec::with_capacity(POINTS);
    for i in 0..POINTS {
        let w = LOWEST_RAD_S * (ratio * i as f64).exp();
        pts.push((w, l(w)?));
    }
    // The point where `f` changes sign between two neighbours, interpolated
    // in log w (and linearly in L).
    let crossings = |f: &dyn Fn(Complex<f64>) -> f64| -> Vec<(f64, Complex<f64>)> {
        pts.windows(2)
            .filter_map(|p| {
                let ((wa, la), (wb, lb)) = (p[0], p[1]);
                let (a, b) = (f(la), f(lb));
                (a != 0.0 && (a > 0.0) != (b > 0.0)).then(|| {
                    let t = a / (a - b);
                    ((wa.ln() + t * (wb.ln() - wa.ln())).exp(), la + (lb - la) * t)
                })
            })
            .collect()
    };
    let mut margins = Margins {
        gain_margin_db: None,
        phase_crossover_rad_s: None,
        gain_reduction_margin_db: None,
        phase_margin_deg: None,
        gain_crossover_rad_s: None,
        delay_margin_s: None,
    };
    for (w, l) in crossings(&|l| l.modulus().ln()) {
        let pm = (l.argument() + 2.0 * PI).rem_euclid(2.0 * PI) - PI;
        if margins.phase_margin_deg.is_none_or(|m| pm.abs() < m.to_radians().abs()) {
            margins.phase_margin_deg = Some(pm.to_degrees());
            margins.gain_crossover_rad_s = Some(w);
        }
        // A delay only lags: the phase it must lose to reach -180 deg.
        let lag = (l.argument() + PI).rem_euclid(2.0 * PI);
        margins.delay_margin_s = Some(margins.delay_margin_s.map_or(lag / w, |d| d.min(lag / w)));
    }
    // Only a loop whose phase starts below -180 deg (type 3: an integrator
    // on the rate) needs a least gain; elsewhere a crossing with |L| > 1 is
    // one the closed loop passes on its way to stability, not a margin.
    let low = pts[0].1.argument();
    let needs_gain = low > PI / 2.0 && low < PI - 1e-9;
    for (w, l) in crossings(&|l| l.im).into_iter().filter(|(_, l)| l.re < 0.0) {
        let db = -20.0 * l.modulus().log10();
        if db > 0.0 && margins.gain_margin_db.is_none_or(|m| db < m) {
            margins.gain_margin_db = Some(db);
            margins.phase_crossover_rad_s = Some(w);
        } else if db < 0.0 && needs_gain && margins.gain_reduction_margin_db.is_none_or(|m| db > m) {
            margins.gain_reduction_margin_db = Some(db);
        }
    }
    Ok(margins)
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
    /// roll, with the law's output scaled by `scale` and one sample of delay.
    fn last_swing(plant: AxisPlant, law: impl Into<Law>, scale: f64) -> f64 {
        let law = law.into();
        let (ad, bd) = axis_zoh(plant).unwrap();
        let dt = plant.sample_time_s;
        let (mut x, mut applied) = ([0.01, 0.0, 0.0], 0.0);
        let (mut integrator, mut last_rate) = (0.0, None::<f64>);
        let n = (20.0 / dt) as usize;
        let mut peak = 0.0f64;
        for i in 0..n {
            let (angle, rate) = (x[0], x[1]);
            let u = match law {
                Law::StateFeedback { k } => -(k[0] * angle + k[1] * rate),
                Law::Actuated { .. } => unreachable!("not flown here"),
                Law::CascadedPid { angle_p, rate_p, rate_i, rate_d, input_per_accel } => {
                    let rate_err = -angle_p * angle - rate;
                    let rate_dot = last_rate.map_or(0.0, |r| (rate - r) / dt);
                    last_rate = Some(rate);
                    integrator += rate_i * rate_err * dt;
                    (rate_p * rate_err + integrator - rate_d * rate_dot) * input_per_accel
                }
            };
            x = core::array::from_fn(|r| (0..3).map(|c| ad[(r, c)] * x[c]).sum::<f64>() + bd[(r, 0)] * applied);
            applied = scale * u;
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
            let mr = margins(plant, Law::Actuated { k: r.k }).unwrap();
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

    #[test]
    fn the_cascaded_pid_oscillates_past_either_gain_margin_and_settles_between() {
        let (plant, _) = roll();
        let law = crate::design::predict::px4_like_pid(&plant);
        let m = margins(plant, law).unwrap();
        let up = 10f64.powf(m.gain_margin_db.unwrap() / 20.0);
        let down = 10f64.powf(m.gain_reduction_margin_db.unwrap() / 20.0);
        assert!(down < 1.0 && 1.0 < up, "{m:?}");
        assert!(last_swing(plant, law, 1.0) < 1e-4, "as designed the roll dies out");
        assert!(last_swing(plant, law, 1.1 * up) > 0.01, "past the upper margin the roll grows");
        assert!(last_swing(plant, law, 0.9 * up) < 1e-3, "short of it the roll dies out");
        // The integrator on the rate: too little gain lets it wind the angle into an oscillation.
        assert!(last_swing(plant, law, 0.8 * down) > 0.01, "below the lower margin the roll grows");
        // There the loop is slow (below 1 rad/s): over 20 s the roll has halved.
        assert!(last_swing(plant, law, 1.25 * down) < 0.005, "above it the roll dies out");
    }

    /// The spectral radius of the tilt quad's loop `g` with rotor `j`'s
    /// command scaled by `s` and one sample of delay on every rotor (`A` =
    /// `N` + 4 states).
    fn tilt_radius<const N: usize, const A: usize>(
        g: &crate::design::scheduled::ScheduledGain<N>,
        j: usize,
        s: f64,
    ) -> f64 {
        assert_eq!(A, N + 4);
        let a = Mat::<f64, A, A>::from_fn(|r, c| match (r < N, c < N) {
            (true, true) => g.ad[(r, c)],
            (true, false) => g.bd[(r, c - N)],
            (false, true) => -g.k[(r - N, c)] * if r - N == j { s } else { 1.0 },
            (false, false) => 0.0,
        });
        crate::design::attitude::spectral_radius(&a)
    }

    /// Every rotor's gain margin is where the closed loop turns unstable.
    fn holds_at_the_margins<const N: usize, const A: usize>(g: &crate::design::scheduled::ScheduledGain<N>, ts: f64) {
        let m = channel_margins(&g.ad, &g.bd, &g.k, ts).unwrap();
        assert!(tilt_radius::<N, A>(g, 0, 1.0) < 1.0, "the design is stable");
        for (j, mj) in m.iter().enumerate() {
            let gm = 10f64.powf(mj.gain_margin_db.unwrap() / 20.0);
            assert!(gm > 1.2, "rotor {}: {mj:?}", j + 1);
            let (below, past) = (tilt_radius::<N, A>(g, j, 0.97 * gm), tilt_radius::<N, A>(g, j, 1.03 * gm));
            assert!(below < 1.0 && past > 1.0, "rotor {}: {below} {past} {mj:?} at {:?}", j + 1, g.point);
            // A loop whose gain stays below 1 has no crossover (None); a
            // delay only lags, and these rotors take more than a sample.
            assert!(mj.delay_margin_s.is_none_or(|d| d > 0.01), "rotor {}: {mj:?}", j + 1);
            assert!(mj.gain_reduction_margin_db.is_none(), "{mj:?}");
        }
    }

    #[test]
    fn each_rotor_of_the_tilt_quad_loses_the_loop_past_its_own_gain_margin() {
        use crate::design::scheduled::{BRYSON_SPANS, DOCUMENT_WEIGHTS, DesignPoint, bryson_weights, design4, design5};
        use crate::design::trim::{RHO1, table_1};
        use crate::plant::tiltrotor::TiltAirframe;
        let af = TiltAirframe::quad_tilt();
        let document = DOCUMENT_WEIGHTS;
        let trims = table_1(&af, RHO1).unwrap();
        for w in [bryson_weights(&af, BRYSON_SPANS).unwrap(), document] {
            for t in &trims {
                let pt = DesignPoint::from(t);
                holds_at_the_margins::<5, 9>(&design5(&af, pt, &w).unwrap(), af.sample_time_s);
                holds_at_the_margins::<4, 8>(&design4(&af, pt, &w).unwrap(), af.sample_time_s);
            }
        }
        // The "+"-symmetric hover: opposite rotors see the same loop.
        let hover = DesignPoint::from(&trims[4]);
        let g = design5(&af, hover, &bryson_weights(&af, BRYSON_SPANS).unwrap()).unwrap();
        let m = channel_margins(&g.ad, &g.bd, &g.k, af.sample_time_s).unwrap();
        assert!((m[0].gain_margin_db.unwrap() - m[2].gain_margin_db.unwrap()).abs() < 1e-6, "{m:?}");
    }
}

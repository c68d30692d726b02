//! Predicted step responses of the attitude loops: one axis of the design
//! model (the double integrator with the inertia and arm of the airframe,
//! held over each sample), the motors' first-order lag in front of it, and
//! the law's own linear form: state feedback `u = -K [angle - ref, rate]`
//! (pole placement, LQR, and TV-LQR at rest, where it is the DLQR), or the
//! cascade of an angle P and a rate PID. A yardstick that shares no code
//! with the flight path: a flight whose rise, overshoot or settling strays
//! from it has a loop gain that is not the designed one.

use super::DesignError;
use super::zoh::zoh;
use crate::matrix::Mat;

/// The linear form of a law on one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Law {
    /// `u = -k[0] (angle - ref) - k[1] rate`.
    StateFeedback { k: [f64; 2] },
    /// The robust LQR: `u = -k[0] (angle - ref) - k[1] rate - k[2] applied`,
    /// the applied input from the vehicle's model (here exact: the plant's).
    Actuated { k: [f64; 3] },
    /// Angle P to a rate setpoint, rate PID to an angular acceleration
    /// (derivative on the measured rate), times `input_per_accel`.
    CascadedPid { angle_p: f64, rate_p: f64, rate_i: f64, rate_d: f64, input_per_accel: f64 },
}

/// One axis of the vehicle as the designs see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPlant {
    /// Angular acceleration per unit control input (`l / I` or `1 / I`).
    pub input_gain: f64,
    pub sample_time_s: f64,
    /// The motors' time constant: the control input acts through it (0: at once).
    pub motor_lag_s: f64,
}

/// The axis held over each sample: state `[angle, rate, applied input]`,
/// the applied input following the command through the motors' lag (on
/// yaw the vehicle's spin-up filter cancels the rotors' reaction, so its
/// yaw is this model too: `fc::mixer::SpinUpFilter`).
pub fn axis_zoh(plant: AxisPlant) -> Result<(Mat<f64, 3, 3>, Mat<f64, 3, 1>), DesignError> {
    let g = plant.input_gain;
    let dt = plant.sample_time_s;
    // State [angle, rate, applied input]; the input follows the command with the lag.
    Ok(if plant.motor_lag_s > 0.0 {
        let tau = plant.motor_lag_s;
        let a = Mat::from_rows([[0.0, 1.0, 0.0], [0.0, 0.0, g], [0.0, 0.0, -1.0 / tau]]);
        let b = Mat::from_rows([[0.0], [0.0], [1.0 / tau]]);
        zoh(&a, &b, dt)?
    } else {
        // No lag: the applied input is the command, held over the sample.
        let (a2, b2) = zoh(&Mat::from_rows([[0.0, 1.0], [0.0, 0.0]]), &Mat::from_rows([[0.0], [g]]), dt)?;
        let a = Mat::from_rows([[a2[(0, 0)], a2[(0, 1)], 0.0], [a2[(1, 0)], a2[(1, 1)], 0.0], [0.0, 0.0, 0.0]]);
        let b = Mat::from_rows([[b2[(0, 0)]], [b2[(1, 0)]], [1.0]]);
        (a, b)
    })
}

/// The angle at each sample after a step of `step_rad` at sample 0, from rest.
pub fn step_response(plant: AxisPlant, law: Law, step_rad: f64, samples: usize) -> Result<Vec<f64>, DesignError> {
    let dt = plant.sample_time_s;
    let (ad, bd) = axis_zoh(plant)?;
    let mut x = Mat::<f64, 3, 1>::zeros();
    let (mut integrator, mut last_rate) = (0.0, None::<f64>);
    let mut out = Vec::with_capacity(samples);
    for _ in 0..samples {
        let (angle, rate) = (x[(0, 0)], x[(1, 0)]);
        let u = match law {
            Law::StateFeedback { k } => -k[0] * (angle - step_rad) - k[1] * rate,
            Law::Actuated { k } => -k[0] * (angle - step_rad) - k[1] * rate - k[2] * x[(2, 0)],
            Law::CascadedPid { angle_p, rate_p, rate_i, rate_d, input_per_accel } => {
                let rate_err = -angle_p * (angle - step_rad) - rate;
                let rate_dot = last_rate.map_or(0.0, |r| (rate - r) / dt);
                last_rate = Some(rate);
                integrator += rate_i * rate_err * dt;
                (rate_p * rate_err + integrator - rate_d * rate_dot) * input_per_accel
            }
        };
        x = ad * x + bd * Mat::from_rows([[u]]);
        out.push(x[(0, 0)]);
    }
    Ok(out)
}

/// The state at each sample of a discrete state-feedback loop
/// `x+ = A x + B u`, `u = -K (x - x_ref)`, from rest, after a step of the
/// reference to `x_ref` at sample 0: the design model closed by its own
/// gain (a multivariable design, such as the tilt quad's scheduled LQR, in
/// deviations from its equilibrium).
pub fn state_feedback_step<const N: usize, const M: usize>(
    ad: &Mat<f64, N, N>,
    bd: &Mat<f64, N, M>,
    k: &Mat<f64, M, N>,
    x_ref: &Mat<f64, N, 1>,
    samples: usize,
) -> Vec<Mat<f64, N, 1>> {
    let mut x = Mat::<f64, N, 1>::zeros();
    let mut out = Vec::with_capacity(samples);
    for _ in 0..samples {
        let u = (*k * (x - *x_ref)).scale(-1.0);
        x = *ad * x + *bd * u;
        out.push(x);
    }
    out
}

/// Rise (10 to 90 %), overshoot and 2 % settling of a step response
/// sampled every `dt` from the step, measured as the flight metrics are
/// (the first sample past each level; the last one outside the band).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepMetrics {
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    pub settling_time_s: Option<f64>,
}

pub fn step_metrics(angle_rad: &[f64], dt: f64, step_rad: f64) -> StepMetrics {
    let frac = |a: f64| a / step_rad;
    // Sample i is the angle at (i + 1) dt after the step.
    let t = |i: usize| (i + 1) as f64 * dt;
    let t10 = angle_rad.iter().position(|&a| frac(a) >= 0.1).map(t);
    let t90 = angle_rad.iter().position(|&a| frac(a) >= 0.9).map(t);
    let peak = angle_rad.iter().map(|&a| frac(a)).fold(f64::NEG_INFINITY, f64::max);
    let outside = angle_rad.iter().rposition(|&a| (a - step_rad).abs() > 0.02 * step_rad.abs());
    StepMetrics {
        rise_time_s: t10.zip(t90).map(|(a, b)| b - a),
        overshoot_pct: ((peak - 1.0) * 100.0).max(0.0),
        settling_time_s: match outside {
            None => Some(0.0),
            Some(i) if i + 1 < angle_rad.len() => Some(t(i + 1)),
            Some(_) => None,
        },
    }
}

/// A cascade with PX4's angle P and the vehicle's default rate gains on
/// `plant` (for tests).
#[cfg(test)]
pub(crate) fn px4_like_pid(plant: &AxisPlant) -> Law {
    Law::CascadedPid { angle_p: 6.5, rate_p: 25.0, rate_i: 20.0, rate_d: 0.3, input_per_accel: 1.0 / plant.input_gain }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::Airframe;
    use crate::design::attitude::{AttitudeParams, Axis, THESIS_POLES, pole_placement};

    fn roll() -> (AttitudeParams<f64>, AxisPlant) {
        let ap = AttitudeParams::<f64>::from_airframe(&Airframe::quad_plus());
        let plant =
            AxisPlant { input_gain: ap.input_gain(Axis::Roll), sample_time_s: ap.sample_time_s, motor_lag_s: 0.0 };
        (ap, plant)
    }

    fn pp_law(ap: &AttitudeParams<f64>) -> Law {
        let k = pole_placement(ap, THESIS_POLES).unwrap()[0].k_discrete;
        Law::StateFeedback { k: [k[(0, 0)], k[(0, 1)]] }
    }

    #[test]
    fn the_placed_poles_give_the_textbook_second_order_step() {
        // omega_n 10, zeta 0.8 placed on the ZOH model: overshoot
        // exp(-pi zeta / sqrt(1 - zeta^2)) = 1.5 %, the 10-90 % rise of that
        // pair 0.24 s, 2 % settling 0.38 s.
        let (ap, plant) = roll();
        let y = step_response(plant, pp_law(&ap), 0.1, 300).unwrap();
        let m = step_metrics(&y, plant.sample_time_s, 0.1);
        assert!((y[299] - 0.1).abs() < 1e-9, "no steady-state error on a double integrator");
        let textbook = 100.0 * (-std::f64::consts::PI * 0.8 / 0.6f64).exp();
        assert!((m.overshoot_pct - textbook).abs() < 0.2, "{m:?} vs {textbook}");
        assert!((m.rise_time_s.unwrap() - 0.24).abs() < 0.015, "{m:?}");
        assert!((m.settling_time_s.unwrap() - 0.38).abs() < 0.03, "{m:?}");
    }

    #[test]
    fn scaling_the_torque_per_command_moves_the_damping_with_its_square_root() {
        // Both gains scale with the input gain: omega_n and zeta each grow
        // with its square root. x1.5: zeta 0.98, no overshoot; /1.5: zeta
        // 0.65, about 7 %.
        let (ap, plant) = roll();
        let at = |g: f64| {
            let p = AxisPlant { input_gain: plant.input_gain * g, ..plant };
            step_metrics(&step_response(p, pp_law(&ap), 0.1, 300).unwrap(), 0.01, 0.1)
        };
        assert!(at(1.5).overshoot_pct < 0.1, "{:?}", at(1.5));
        assert!(at(1.0 / 1.5).overshoot_pct > 5.0, "{:?}", at(1.0 / 1.5));
    }

    #[test]
    fn a_response_outside_the_band_at_its_end_has_not_settled() {
        let step = 0.1;
        let mut y: Vec<f64> = (1..=100).map(|i| step * (1.0 - (-(i as f64) * 0.05).exp())).collect();
        // 1 - exp(-5) at the end: 0.7 % short, inside the 2 % band since 1 - exp(-3.95).
        let m = step_metrics(&y, 0.01, step);
        assert!((m.settling_time_s.unwrap() - 0.79).abs() < 1e-9, "{m:?}");
        *y.last_mut().unwrap() = 0.5 * step;
        assert_eq!(step_metrics(&y, 0.01, step).settling_time_s, None);
        // Rise 10 to 90 %: ln 9 / 5 s, to the sample.
        assert!((m.rise_time_s.unwrap() - 0.44).abs() < 1e-9, "{m:?}");
        assert_eq!(m.overshoot_pct, 0.0);
    }

    #[test]
    fn the_multivariable_loop_on_one_axis_is_the_axis_prediction() {
        // [angle, rate] of the ZOH double integrator closed by the same gain.
        let (ap, plant) = roll();
        let Law::StateFeedback { k } = pp_law(&ap) else { unreachable!() };
        let (ad, bd) =
            zoh(&Mat::from_rows([[0.0, 1.0], [0.0, 0.0]]), &Mat::from_rows([[0.0], [plant.input_gain]]), 0.01).unwrap();
        let x = state_feedback_step(&ad, &bd, &Mat::from_rows([k]), &Mat::from_rows([[0.1], [0.0]]), 300);
        let y = step_response(plant, Law::StateFeedback { k }, 0.1, 300).unwrap();
        for (x, y) in x.iter().zip(&y) {
            assert!((x[(0, 0)] - y).abs() < 1e-12, "{} vs {y}", x[(0, 0)]);
        }
        // It gets there, without a steady-state error.
        assert!((x[299][(0, 0)] - 0.1).abs() < 1e-9 && x[299][(1, 0)].abs() < 1e-9);
    }

    #[test]
    fn the_lagged_prediction_is_the_continuous_loop_integrated_finely() {
        // The same loop integrated at 10 us: the command held over each
        // 10 ms sample, the applied input following it with the 30 ms lag.
        let (ap, plant) = roll();
        let plant = AxisPlant { motor_lag_s: 0.03, ..plant };
        let law = pp_law(&ap);
        let Law::StateFeedback { k } = law else { unreachable!() };
        let y = step_response(plant, law, 0.1, 100).unwrap();
        let (mut angle, mut rate, mut applied) = (0.0f64, 0.0f64, 0.0f64);
        let h = 1e-5;
        for (i, want) in y.iter().enumerate() {
            let u = -k[0] * (angle - 0.1) - k[1] * rate;
            for _ in 0..1000 {
                applied += (u - applied) / plant.motor_lag_s * h;
                rate += plant.input_gain * applied * h;
                angle += rate * h;
            }
            assert!((angle - want).abs() < 2e-4, "sample {i}: {angle} vs {want}");
        }
        // The lag speeds the rise of this loop and damps its overshoot.
        let lagged = step_metrics(&step_response(plant, law, 0.1, 300).unwrap(), 0.01, 0.1);
        assert!(lagged.rise_time_s.unwrap() < 0.2 && lagged.overshoot_pct < 1.0, "{lagged:?}");
    }

    #[test]
    fn the_cascade_reaches_its_reference() {
        let (_, plant) = roll();
        let law = px4_like_pid(&plant);
        let y = step_response(plant, law, 0.1, 500).unwrap();
        assert!((y[499] - 0.1).abs() < 1e-3, "{}", y[499]);
        assert!(y[5] > 0.0, "a positive step moves the angle positive");
    }
}

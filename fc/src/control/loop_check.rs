//! Every law's loops checked on the model as the vehicle flies it, before
//! the law is taken: each axis held over the sample behind the motors'
//! lag, the rotors' spin-up reaction on yaw ([`yaw_reaction_s`]) with the
//! spin-up filter that shapes the yaw command for it ([`spin_up_alpha`]),
//! and the law's own states (the robust LQR's model of its motors, the
//! PID's integrator and last rate). A law whose closed loop has a pole past
//! [`LOOP_POLE_MAX`] per sample is refused, naming the axis: a pole near
//! `z = -1` is the motors driven from one limit to the other every sample.
//! Raw gains, which may couple the axes, are checked as one loop
//! ([`super::state_feedback::raw_gains`]).
//!
//! The reaction is checked at twice the one the filter cancels: the
//! rotors slowed to a quarter of their hover thrust by a large command,
//! where the spin-up kicks twice as hard.
//!
//! [`yaw_reaction_s`]: common::design::attitude::yaw_reaction_s
//! [`spin_up_alpha`]: common::design::attitude::spin_up_alpha

use super::pid::PidConfig;
use super::state_feedback::Gains;
use common::design::attitude::{AttitudeParams, Axis, lagged_axis_zoh, spectral_radius, spin_up_alpha};
use common::matrix::Mat;
use common::param::{LOOP_POLE_MAX, ParamError};

/// How much harder than the filter expects the spin-up may kick.
const REACTION_MARGIN: f32 = 2.0;

/// One axis's loop: states `[angle, rate, applied, filtered command, c1, c2]`
/// (`c1`, `c2` the law's own), the law `u = f s`, the law's states
/// `c+ = ctrl s + ctrl_u u`.
struct AxisLoop {
    f: [f32; 6],
    ctrl: [[f32; 6]; 2],
    ctrl_u: [f32; 2],
}

/// One axis open, from the law's command `u`: states `[angle, rate,
/// applied, filtered command]`, the plant taking the filtered command
/// `y = (1 - alpha) y_prev + alpha u`.
pub fn open_axis(params: &AttitudeParams<f32>, axis: Axis) -> (Mat<f32, 4, 4>, [f32; 4]) {
    let ts = params.sample_time_s;
    let alpha = spin_up_alpha(params.reaction_s(axis), ts);
    let actual = REACTION_MARGIN * params.reaction_s(axis);
    let (ad, bd) = lagged_axis_zoh(params.input_gain(axis), params.motor_time_constant_s, actual, ts);
    let mut a = Mat::<f32, 4, 4>::zeros();
    let mut b = [0.0f32; 4];
    for r in 0..3 {
        for c in 0..3 {
            a[(r, c)] = ad[(r, c)];
        }
        a[(r, 3)] = bd[(r, 0)] * (1.0 - alpha);
        b[r] = bd[(r, 0)] * alpha;
    }
    a[(3, 3)] = 1.0 - alpha;
    b[3] = alpha;
    (a, b)
}

/// The closed loop of `axis` under `law`, as a 6x6 transition matrix.
fn closed(params: &AttitudeParams<f32>, axis: Axis, law: &AxisLoop) -> Mat<f32, 6, 6> {
    let (plant, bp) = open_axis(params, axis);
    let mut a = Mat::<f32, 6, 6>::zeros();
    let mut b = [0.0f32; 6];
    for r in 0..4 {
        for c in 0..4 {
            a[(r, c)] = plant[(r, c)];
        }
        b[r] = bp[r];
    }
    for (j, (row, u)) in law.ctrl.iter().zip(law.ctrl_u).enumerate() {
        for c in 0..6 {
            a[(4 + j, c)] = row[c];
        }
        b[4 + j] = u;
    }
    // Closed by u = f s.
    for r in 0..6 {
        for c in 0..6 {
            a[(r, c)] += b[r] * law.f[c];
        }
    }
    a
}

/// The state-feedback gains' loops (the time-varying LQR at hover, where
/// it is the steady-state DLQR, `hover`; raw gains through
/// [`super::state_feedback::raw_gains`]' own check).
pub fn check_gains(
    params: &AttitudeParams<f32>,
    gains: &Gains,
    hover: Option<[[f32; 2]; 3]>,
) -> Result<(), ParamError> {
    for axis in Axis::ALL {
        let i = axis.index();
        let law = match gains {
            Gains::PerAxis(k) => per_axis(k[i][0], k[i][1], 0.0, [0.0; 2]),
            Gains::Actuated(g) => per_axis(g.k[i][0], g.k[i][1], g.k[i][2], g.model[i]),
            Gains::TimeVarying(_) => match hover {
                Some(k) => per_axis(k[i][0], k[i][1], 0.0, [0.0; 2]),
                None => continue,
            },
            Gains::Full(_) => continue,
        };
        check_axis(params, axis, &law)?;
    }
    Ok(())
}

/// `u = -(k0 angle + k1 rate + k2 m)`, `m+ = model[0] m + model[1] u`.
fn per_axis(k0: f32, k1: f32, k2: f32, model: [f32; 2]) -> AxisLoop {
    AxisLoop {
        f: [-k0, -k1, 0.0, 0.0, -k2, 0.0],
        ctrl: [[0.0, 0.0, 0.0, 0.0, model[0], 0.0], [0.0; 6]],
        ctrl_u: [model[1], 0.0],
    }
}

/// The cascaded PID's loops: the rate error `e = -P_angle angle - rate`,
/// the integrator updated before use, the derivative on the measured rate.
pub fn check_pid(params: &AttitudeParams<f32>, cfg: &PidConfig) -> Result<(), ParamError> {
    let dt = params.sample_time_s;
    for axis in Axis::ALL {
        let i = axis.index();
        let (a, ipa) = (cfg.axes[i], cfg.input_per_accel[i]);
        let p_i = a.rate_p + a.rate_i * dt;
        let d = a.rate_d / dt;
        let law = AxisLoop {
            f: [-ipa * p_i * a.angle_p, -ipa * (p_i + d), 0.0, 0.0, ipa, ipa * d],
            ctrl: [[-a.rate_i * dt * a.angle_p, -a.rate_i * dt, 0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]],
            ctrl_u: [0.0; 2],
        };
        check_axis(params, axis, &law)?;
    }
    Ok(())
}

fn check_axis(params: &AttitudeParams<f32>, axis: Axis, law: &AxisLoop) -> Result<(), ParamError> {
    let rho = spectral_radius(&closed(params, axis, law));
    // Written to pass a NaN through to the refusal.
    if rho <= LOOP_POLE_MAX {
        Ok(())
    } else {
        Err(ParamError::Unstable { magnitude: rho, limit: LOOP_POLE_MAX, state: axis.name() })
    }
}
#[cfg(test)]
mod tests {
    use crate::params::{model, plus_law};
    use common::param::{self as p, ParamError, ParamSet, controller};

    fn law_of(changes: &[(p::ParamId, f32)]) -> Result<(), ParamError> {
        let mut ps = ParamSet::default();
        for &(id, v) in changes {
            ps.set(id, v).unwrap();
        }
        plus_law(&ps, &model(&ps, 0.01)).map(|_| ())
    }

    #[test]
    fn every_default_law_passes_and_one_past_its_motors_lag_is_refused_naming_the_axis() {
        for ctl in [controller::POLE_PLACEMENT, controller::LQR, controller::TVLQR, controller::PID] {
            assert_eq!(law_of(&[(p::CTRL_TYPE, ctl as f32)]), Ok(()), "CTRL_TYPE {ctl}");
        }
        assert_eq!(law_of(&[(p::CTRL_TYPE, controller::ROBUST_LQR as f32)]), Ok(()));
        // Poles at 40 rad/s on the double integrator: three times the
        // crossover the 30 ms motors leave room for.
        match law_of(&[(p::PP_OMEGA_N, 40.0)]) {
            Err(ParamError::Unstable { magnitude, state, .. }) => assert!(magnitude > 1.0 && state == "roll"),
            other => panic!("{other:?}"),
        }
        // The same poles on motors a third as slow: it is the lag.
        assert_eq!(law_of(&[(p::PP_OMEGA_N, 40.0), (p::MDL_TAU_M, 0.01)]), Ok(()));
        // Slower motors in the model refuse every law that ignores them.
        assert!(
            law_of(&[(p::MDL_TAU_M, 0.2)]).is_err() && law_of(&[(p::CTRL_TYPE, 3.0), (p::MDL_TAU_M, 0.2)]).is_err()
        );
    }

    #[test]
    fn without_the_spin_up_filter_the_yaw_loop_of_a_fast_law_runs_away_at_the_sample_rate() {
        use super::*;
        use crate::control::state_feedback::pole_placement_gains;
        use common::design::sylvester::SecondOrder;
        let ps = ParamSet::default();
        let ap = model(&ps, 0.01);
        let Ok(Gains::PerAxis(k)) = pole_placement_gains(&ap, SecondOrder { omega_n_rad_s: 13.0, zeta: 0.8 }) else {
            panic!()
        };
        let yaw = per_axis(k[2][0], k[2][1], 0.0, [0.0; 2]);
        assert!(spectral_radius(&closed(&ap, Axis::Yaw, &yaw)) < 1.0, "filtered, it is stable");
        // No filter against the same spin-up: the yaw rate flips sign
        // every sample and grows (a pole past -1), the ESCs driven from one
        // limit to the other.
        let (ad, bd) =
            lagged_axis_zoh(ap.input_gain(Axis::Yaw), ap.motor_time_constant_s, ap.yaw_reaction_s, ap.sample_time_s);
        let kk = [k[2][0], k[2][1], 0.0];
        let m = Mat::<f32, 3, 3>::from_fn(|r, c| ad[(r, c)] - bd[(r, 0)] * kk[c]);
        assert!(spectral_radius(&m) > 1.0, "unfiltered, the yaw loop grows");
        let mut x = Mat::<f32, 3, 1>::from_rows([[0.0], [0.01], [0.0]]);
        let mut rates = [0.0f32; 3];
        for i in 0..300 {
            x = m * x;
            if i >= 297 {
                rates[i - 297] = x[(1, 0)];
            }
        }
        assert!(rates[0] * rates[1] < 0.0 && rates[1] * rates[2] < 0.0, "{rates:?}");
        assert!(rates[2].abs() > 0.01, "it grew: {rates:?}");
    }
}

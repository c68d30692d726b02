//! The state-feedback laws of document 000 on `x = [angle, rate]` per axis:
//! `u = -K (x - x_sp) - u_i`, where the optional integral action
//! `u_i = K_angle * CTRL_INT_RATE * integral(angle error)` removes the steady
//! offset a constant disturbance leaves (model.md correction 13). With it off
//! the law is the document's exactly.
//!
//! The gains come from one of four designs, computed on the vehicle:
//! discrete pole placement (Sylvester on the ZOH pair), steady-state DLQR,
//! the time-varying LQR (one ZOH + Riccati step per sample), or the robust
//! LQR, which also feeds back the input the motors apply, from the vehicle's
//! model of their lag run on its own commands.

use super::{AttitudeSetpoint, AttitudeState, ControlInputs, angle_error, axis_saturated};
use common::design::DesignError;
use common::design::attitude::{
    AttitudeParams, Axis, LqrWeights, TvLqr, TvStart, lqr_design, pole_placement, robust_lqr_design, spectral_radius,
};
use common::design::sylvester::SecondOrder;
use common::matrix::Mat;
use common::mixer::Saturation;
use common::param::{ParamError, RAW_POLE_MAX};

/// Where the gain comes from.
// The core cannot box: both variants live in place (no heap on the vehicle).
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gains {
    /// Fixed per-axis gains `[K_angle, K_rate]`.
    PerAxis([[f32; 2]; 3]),
    /// The time-varying LQR: `K` (3x6 on `[roll p pitch q yaw r]`) updated every sample.
    TimeVarying(TvLqr<f32>),
    /// The robust LQR on `[angle, rate, applied input]` per axis.
    Actuated(ActuatedGains),
    /// A fixed 3x6 `K` on `[roll p pitch q yaw r]` (raw gains, checked).
    Full(Mat<f32, 3, 6>),
}

/// The robust LQR's gains and its estimate of the applied inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatedGains {
    pub k: [[f32; 3]; 3],
    /// `applied+ = model[0] applied + model[1] u` per axis.
    pub model: [[f32; 2]; 3],
    /// The applied input per axis, as the model has it (N, N, N m): the
    /// motors' lag run on what the mixer achieved ([`StateFeedback::applied`]).
    pub applied: [f32; 3],
}

/// Integral action settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegralAction {
    pub enabled: bool,
    /// 1/s: the integral gain is `K_angle * rate`.
    pub rate_per_s: f32,
    /// Limit of `|u_i|` per axis.
    pub max: f32,
}

impl IntegralAction {
    pub const OFF: Self = Self { enabled: false, rate_per_s: 0.0, max: 0.0 };
}

/// A state-feedback attitude controller.
#[derive(Clone, Debug)]
pub struct StateFeedback {
    gains: Gains,
    integral: IntegralAction,
    /// `u_i` per axis.
    integrator: [f32; 3],
}

/// `u = -K e` over `e = [roll, p, pitch, q, yaw, r]` errors.
fn full_feedback(k: &Mat<f32, 3, 6>, e_angle: &[f32; 3], e_rate: &[f32; 3]) -> [f32; 3] {
    let err =
        Mat::<f32, 6, 1>::from_rows([[e_angle[0]], [e_rate[0]], [e_angle[1]], [e_rate[1]], [e_angle[2]], [e_rate[2]]]);
    let ku = *k * err;
    [-ku[(0, 0)], -ku[(1, 0)], -ku[(2, 0)]]
}

/// The states of the raw-gain check, in its matrix's order.
const RAW_STATES: [&str; 12] = [
    "roll angle",
    "roll rate",
    "roll input",
    "roll command",
    "pitch angle",
    "pitch rate",
    "pitch input",
    "pitch command",
    "yaw angle",
    "yaw rate",
    "yaw input",
    "yaw command",
];

/// Raw gains `k` (3x6 on `[roll p pitch q yaw r]`), accepted only if the
/// closed loop on the model as it flies ([`super::loop_check::open_axis`]:
/// each axis held behind the motors' lag, the yaw with the rotors' spin-up
/// and its filter) has every pole within [`RAW_POLE_MAX`] per sample; else
/// the slowest pole's magnitude and the state it moves most (the dominant
/// direction of its powers) say why.
pub fn raw_gains(params: &AttitudeParams<f32>, k: Mat<f32, 3, 6>) -> Result<Gains, ParamError> {
    let mut a = Mat::<f32, 12, 12>::zeros();
    let mut b = Mat::<f32, 12, 3>::zeros();
    for axis in Axis::ALL {
        let i = axis.index();
        let (ad, bd) = super::loop_check::open_axis(params, axis);
        for r in 0..4 {
            for c in 0..4 {
                a[(4 * i + r, 4 * i + c)] = ad[(r, c)];
            }
            b[(4 * i + r, i)] = bd[r];
        }
    }
    // u = -K over the angle and rate of each axis (not the applied input).
    let mut k12 = Mat::<f32, 3, 12>::zeros();
    for row in 0..3 {
        for axis in 0..3 {
            k12[(row, 4 * axis)] = k[(row, 2 * axis)];
            k12[(row, 4 * axis + 1)] = k[(row, 2 * axis + 1)];
        }
    }
    let closed = a - b * k12;
    let rho = spectral_radius(&closed);
    if rho <= RAW_POLE_MAX {
        return Ok(Gains::Full(k));
    }
    // The slowest mode: where repeated steps of the closed loop end up.
    let mut x = Mat::<f32, 12, 1>::from_rows(core::array::from_fn(|i| [1.0 + 0.1 * i as f32]));
    for _ in 0..200 {
        x = closed * x;
        let s = x.max_abs();
        if !(s > 0.0) {
            break;
        }
        x = x.scale(1.0 / s);
    }
    let state = (0..12).max_by(|&i, &j| x[(i, 0)].abs().total_cmp(&x[(j, 0)].abs())).unwrap_or(0);
    Err(ParamError::Unstable { magnitude: rho, limit: RAW_POLE_MAX, state: RAW_STATES[state] })
}

/// Pole-placement gains on the ZOH pair (discrete, as the vehicle runs it).
pub fn pole_placement_gains(params: &AttitudeParams<f32>, poles: SecondOrder<f64>) -> Result<Gains, DesignError> {
    let d = pole_placement(params, poles)?;
    Ok(Gains::PerAxis(d.map(|a| [a.k_discrete[(0, 0)], a.k_discrete[(0, 1)]])))
}

/// Steady-state DLQR gains.
pub fn lqr_gains(params: &AttitudeParams<f32>, w: LqrWeights<f32>) -> Result<Gains, DesignError> {
    let d = lqr_design(params, w)?;
    Ok(Gains::PerAxis(d.map(|a| [a.k_discrete[(0, 0)], a.k_discrete[(0, 1)]])))
}

/// The LQR with a prescribed degree of stability (`decay_rate_rad_s`).
pub fn robust_lqr_gains(
    params: &AttitudeParams<f32>,
    w: LqrWeights<f32>,
    decay_rate_rad_s: f32,
) -> Result<Gains, DesignError> {
    let d = robust_lqr_design(params, w, decay_rate_rad_s)?;
    Ok(Gains::Actuated(ActuatedGains { k: d.map(|a| a.k), model: d.map(|a| a.model), applied: [0.0; 3] }))
}

/// The time-varying LQR, its recursion started as `start` says at each arming.
pub fn tvlqr_gains(params: &AttitudeParams<f32>, w: LqrWeights<f32>, start: TvStart) -> Result<Gains, DesignError> {
    Ok(Gains::TimeVarying(TvLqr::starting(*params, w, start)?))
}

impl StateFeedback {
    pub fn new(gains: Gains, integral: IntegralAction) -> Self {
        Self { gains, integral, integrator: [0.0; 3] }
    }

    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    pub fn set_integral(&mut self, integral: IntegralAction) {
        self.integral = integral;
        if !integral.enabled {
            self.integrator = [0.0; 3];
        }
    }

    /// A new flight: the integrator empty, the TV-LQR's recursion at its start.
    pub fn reset(&mut self) {
        self.integrator = [0.0; 3];
        match &mut self.gains {
            Gains::TimeVarying(tv) => tv.restart(),
            Gains::Actuated(g) => g.applied = [0.0; 3],
            Gains::PerAxis(_) | Gains::Full(_) => {}
        }
    }

    /// Keep another instance's integrator (new gains without a bump).
    pub fn take_integrator_from(&mut self, other: &StateFeedback) {
        if self.integral.enabled {
            self.integrator = other.integrator;
        }
    }

    /// The angle gain of each axis (for the integral action).
    fn angle_gain(&self, axis: usize) -> f32 {
        match &self.gains {
            Gains::PerAxis(k) => k[axis][0],
            Gains::TimeVarying(tv) => tv.k()[(axis, 2 * axis)],
            Gains::Actuated(g) => g.k[axis][0],
            Gains::Full(k) => k[(axis, 2 * axis)],
        }
    }

    pub fn step(&mut self, sp: &AttitudeSetpoint, x: &AttitudeState, sat: &Saturation, dt: f32) -> ControlInputs {
        let e_angle = angle_error(x, sp);
        let mut e_rate = [0.0; 3];
        for i in 0..3 {
            e_rate[i] = x.rate_frd_rad_s[i] - sp.rate_frd_rad_s[i];
        }
        let mut u = [0.0f32; 3];
        match &mut self.gains {
            Gains::PerAxis(k) => {
                for i in 0..3 {
                    u[i] = -(k[i][0] * e_angle[i] + k[i][1] * e_rate[i]);
                }
            }
            Gains::TimeVarying(tv) => {
                // A failed update (non-finite rates) keeps the previous gain.
                let _ = tv.update(x.rate_frd_rad_s, x.rotor_momentum_z);
                u = full_feedback(tv.k(), &e_angle, &e_rate);
            }
            Gains::Full(k) => u = full_feedback(k, &e_angle, &e_rate),
            Gains::Actuated(g) => {
                for i in 0..3 {
                    u[i] = -(g.k[i][0] * e_angle[i] + g.k[i][1] * e_rate[i] + g.k[i][2] * g.applied[i]);
                }
            }
        }
        if self.integral.enabled {
            for i in 0..3 {
                if !axis_saturated(sat, i) {
                    let ki = self.angle_gain(i) * self.integral.rate_per_s;
                    self.integrator[i] =
                        (self.integrator[i] + ki * e_angle[i] * dt).clamp(-self.integral.max, self.integral.max);
                }
                u[i] -= self.integrator[i];
            }
        }
        u
    }

    /// The inputs the mixer achieved this sample (after its limits): the
    /// robust LQR's model of the motors runs on them, so a saturated axis
    /// does not wind its estimate up with input that never acted.
    pub fn applied(&mut self, achieved: [f32; 3]) {
        if let Gains::Actuated(g) = &mut self.gains {
            for i in 0..3 {
                // A non-finite input would poison the estimate for good.
                if achieved[i].is_finite() {
                    g.applied[i] = g.model[i][0] * g.applied[i] + g.model[i][1] * achieved[i];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::airframe::Airframe;
    use common::design::attitude::THESIS_POLES;

    fn params() -> AttitudeParams<f32> {
        AttitudeParams::from_airframe(&Airframe::quad_plus())
    }

    #[test]
    fn without_integral_action_the_law_is_the_documents() {
        let gains = pole_placement_gains(&params(), THESIS_POLES).unwrap();
        let Gains::PerAxis(k) = gains else { panic!() };
        let mut c = StateFeedback::new(gains, IntegralAction::OFF);
        let x = AttitudeState { euler_rad: [0.1, -0.2, 0.05], rate_frd_rad_s: [0.3, 0.1, -0.2], rotor_momentum_z: 0.0 };
        let u = c.step(&AttitudeSetpoint::default(), &x, &Saturation::default(), 0.01);
        for i in 0..3 {
            let want = -(k[i][0] * x.euler_rad[i] + k[i][1] * x.rate_frd_rad_s[i]);
            assert!((u[i] - want).abs() < 1e-6);
        }
    }

    #[test]
    fn the_robust_lqr_takes_off_the_input_its_motors_already_apply_and_only_what_they_achieved() {
        let gains = robust_lqr_gains(&params(), LqrWeights::thesis(), 0.0).unwrap();
        let Gains::Actuated(g) = gains else { panic!() };
        let mut c = StateFeedback::new(gains, IntegralAction::OFF);
        let sp = AttitudeSetpoint { euler_rad: [0.2, 0.0, 0.0], ..AttitudeSetpoint::default() };
        let (x, sat) = (AttitudeState::default(), Saturation::default());
        let u0 = c.step(&sp, &x, &sat, 0.01)[0];
        assert!(u0 > 0.0, "setpoint right of the state: positive roll input");
        // The motors did not respond (a saturated axis): the estimate stays
        // at zero and so does the command.
        c.applied([0.0; 3]);
        assert_eq!(c.step(&sp, &x, &sat, 0.01)[0], u0);
        // They applied it: the model follows through the lag, and the law
        // asks for less as the motors deliver.
        c.applied([u0, 0.0, 0.0]);
        let Gains::Actuated(after) = *c.gains() else { panic!() };
        assert!((after.applied[0] - g.model[0][1] * u0).abs() < 1e-6, "{after:?}");
        let u1 = c.step(&sp, &x, &sat, 0.01)[0];
        assert!(0.0 < u1 && u1 < u0, "{u1} vs {u0}");
        c.applied([f32::NAN; 3]);
        assert_eq!(*c.gains(), Gains::Actuated(after), "a non-finite input is not taken");
        c.reset();
        let Gains::Actuated(reset) = *c.gains() else { panic!() };
        assert_eq!(reset.applied, [0.0; 3]);
    }

    #[test]
    fn a_roll_right_error_commands_roll_left_input() {
        let mut c = StateFeedback::new(lqr_gains(&params(), LqrWeights::thesis()).unwrap(), IntegralAction::OFF);
        let sp = AttitudeSetpoint { euler_rad: [0.2, 0.0, 0.0], ..AttitudeSetpoint::default() };
        let u = c.step(&sp, &AttitudeState::default(), &Saturation::default(), 0.01);
        assert!(u[0] > 0.0, "setpoint right of the state: positive roll input ({u:?})");
        assert_eq!(u[1], 0.0);
    }

    #[test]
    fn integral_action_grows_against_a_persistent_error_and_holds_when_saturated() {
        let integral = IntegralAction { enabled: true, rate_per_s: 1.0, max: 1.0 };
        let mut c = StateFeedback::new(pole_placement_gains(&params(), THESIS_POLES).unwrap(), integral);
        let x = AttitudeState { euler_rad: [-0.05, 0.0, 0.0], ..AttitudeState::default() };
        let sp = AttitudeSetpoint::default();
        let u0 = c.step(&sp, &x, &Saturation::default(), 0.01)[0];
        for _ in 0..100 {
            c.step(&sp, &x, &Saturation::default(), 0.01);
        }
        let u1 = c.step(&sp, &x, &Saturation::default(), 0.01)[0];
        assert!(u1 > u0, "{u0} -> {u1}");
        let sat = Saturation { roll_pitch: true, ..Saturation::default() };
        let held = c.step(&sp, &x, &sat, 0.01)[0];
        assert!((c.step(&sp, &x, &sat, 0.01)[0] - held).abs() < 1e-7);
        // A reset (at each arming) forgets what was integrated: level and at rest, no input.
        let level = AttitudeState::default();
        assert!(c.step(&sp, &level, &sat, 0.01)[0] > 0.01, "the integrator still acts before the reset");
        c.reset();
        assert!(c.step(&sp, &level, &sat, 0.01)[0].abs() < 1e-7);
    }

    #[test]
    fn time_varying_gain_starts_at_the_steady_state_dlqr() {
        let tv = tvlqr_gains(&params(), LqrWeights::thesis(), TvStart::Dare).unwrap();
        let Gains::PerAxis(k) = lqr_gains(&params(), LqrWeights::thesis()).unwrap() else { panic!() };
        let Gains::TimeVarying(t) = tv else { panic!() };
        assert!((t.k()[(0, 0)] - k[0][0]).abs() < 1e-3 * k[0][0]);
    }

    #[test]
    fn the_forward_tvlqr_answers_a_roll_error_softly_at_each_arming() {
        let sp = AttitudeSetpoint { euler_rad: [0.17, 0.0, 0.0], ..AttitudeSetpoint::default() };
        let x = AttitudeState::default();
        let (w, sat) = (LqrWeights::thesis(), Saturation::default());
        let mut dlqr = StateFeedback::new(lqr_gains(&params(), w).unwrap(), IntegralAction::OFF);
        let mut fwd = StateFeedback::new(tvlqr_gains(&params(), w, TvStart::Forward).unwrap(), IntegralAction::OFF);
        let full = dlqr.step(&sp, &x, &sat, 0.01)[0];
        let first = fwd.step(&sp, &x, &sat, 0.01)[0];
        // The same direction (roll right), a small fraction of the push.
        assert!(first > 0.0 && first < 0.1 * full, "forward {first} vs DLQR {full}");
        for _ in 0..500 {
            fwd.step(&sp, &x, &sat, 0.01);
        }
        let grown = fwd.step(&sp, &x, &sat, 0.01)[0];
        assert!((grown - full).abs() < 0.02 * full, "grown to the DLQR's: {grown} vs {full}");
        // Arming again starts the recursion again.
        fwd.reset();
        assert!((fwd.step(&sp, &x, &sat, 0.01)[0] - first).abs() < 1e-6);
    }

    #[test]
    fn raw_gains_fly_when_the_model_closes_stable_and_are_refused_naming_the_pole_else() {
        let ap = AttitudeParams::<f32>::from_airframe(&common::airframe::Airframe::quad_plus());
        // The pole-placement gains as raw gains: stable, and they fly as given.
        let mut k = Mat::<f32, 3, 6>::zeros();
        for (i, [ka, kr]) in [[5.565, 0.9189], [5.791, 0.9562], [3.184, 0.5257]].into_iter().enumerate() {
            k[(i, 2 * i)] = ka;
            k[(i, 2 * i + 1)] = kr;
        }
        let gains = raw_gains(&ap, k).unwrap();
        let mut c = StateFeedback::new(gains, IntegralAction::OFF);
        let x = AttitudeState { euler_rad: [0.1, 0.0, 0.0], ..AttitudeState::default() };
        let u = c.step(&AttitudeSetpoint::default(), &x, &Saturation::default(), 0.01);
        assert!((u[0] + 0.5565).abs() < 1e-4 && u[1] == 0.0, "rolled right: roll input to the left {u:?}");
        // A pitch gain of the wrong sign: the pitch angle runs away.
        let mut bad = k;
        bad[(1, 2)] = -5.0;
        match raw_gains(&ap, bad) {
            Err(ParamError::Unstable { magnitude, state, .. }) => {
                assert!(magnitude > 1.0 && state.starts_with("pitch"), "{magnitude} {state}")
            }
            other => panic!("{other:?}"),
        }
        // A rate gain so high the sampled loop rings: refused too.
        let mut ringing = k;
        ringing[(2, 5)] = 20.0;
        assert!(matches!(raw_gains(&ap, ringing), Err(ParamError::Unstable { state, .. }) if state.starts_with("yaw")));
        // No gains at all: the double integrator is not stable with a margin.
        assert!(raw_gains(&ap, Mat::zeros()).is_err());
    }
}

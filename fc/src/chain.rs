//! Control chains: what turns the commander's setpoint and the estimate into
//! actuator outputs, one per airframe, behind one trait.
//!
//! - [`PlusChain`]: the "+" quad: pole placement, LQR, TV-LQR or the
//!   cascaded PID, then the mixer and the ESC curve;
//! - [`TiltChain`]: the thrust-vectoring quad: the gain-scheduled LQR over
//!   its table of equilibria, then its ESCs and tilt servos.
//!
//! A chain designs only its own laws ([`ControlChain::retune`]), so a law of
//! one airframe cannot reach the other's chain.

use crate::control::pid::CascadedPid;
use crate::control::scheduled::{self, ScheduledLqr, Switching};
use crate::control::state_feedback::StateFeedback;
use crate::control::{AttitudeSetpoint, AttitudeState, ControlInputs, axis_saturated};
use crate::estimate::AttitudeEstimate;
use crate::mixer::{OutputStage, Outputs, SpinUpFilter, TiltOutputStage};
use crate::params::{self, PlusLaw};
use common::airframe::Airframe;
use common::design::attitude::AttitudeParams;
use common::mixer::Saturation;
use common::param::{ParamError, ParamSet};
use common::plant::tiltrotor::TiltAirframe;

/// What a chain is given each sample.
#[derive(Clone, Copy, Debug)]
pub struct ChainInput<'a> {
    pub armed: bool,
    /// The IMU works: the estimate can be flown on.
    pub imu_ok: bool,
    pub setpoint: &'a AttitudeSetpoint,
    pub estimate: &'a AttitudeEstimate,
    pub thrust_hover: f32,
    pub dt_s: f32,
}

/// What a chain produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct ChainOutput {
    pub outputs: Outputs,
    /// The "+" quad's control inputs (zero for the tilt quad).
    pub control: ControlInputs,
    /// The scheduled LQR's active gain set, 1-based as in Table 1.
    pub scheduled_set: Option<u8>,
}

/// One airframe's control chain.
pub trait ControlChain {
    /// Design the law `ps` selects and hold it until [`Self::apply_pending`];
    /// an error changes nothing.
    fn retune(&mut self, ps: &ParamSet) -> Result<(), ParamError>;
    /// Put the law designed last into force (at a sample boundary). `same`:
    /// the controller kind did not change, so its state carries over.
    fn apply_pending(&mut self, same: bool);
    /// Forget the controller's state (at arming).
    fn reset(&mut self);
    fn run(&mut self, input: &ChainInput<'_>) -> ChainOutput;
}

/// The "+" quad's controller: the law a parameter set selects, with its state.
// No heap on the vehicle: the larger variant lives in place.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum PlusController {
    StateFeedback(StateFeedback),
    Pid(CascadedPid),
}

impl PlusController {
    /// The controller of a designed law, from rest.
    pub fn new(law: PlusLaw) -> Self {
        match law {
            PlusLaw::StateFeedback(gains, integral) => Self::StateFeedback(StateFeedback::new(gains, integral)),
            PlusLaw::Pid(config) => Self::Pid(CascadedPid::new(config)),
        }
    }

    /// One sample: the control inputs for `sp` at state `x`.
    /// Whether the law runs a model of the motors ([`Self::applied`]).
    pub fn models_motors(&self) -> bool {
        matches!(self, Self::StateFeedback(c) if matches!(c.gains(), crate::control::state_feedback::Gains::Actuated(_)))
    }

    /// The inputs the mixer achieved (see [`StateFeedback::applied`]).
    pub fn applied(&mut self, achieved: [f32; 3]) {
        if let Self::StateFeedback(c) = self {
            c.applied(achieved);
        }
    }

    pub fn step(&mut self, sp: &AttitudeSetpoint, x: &AttitudeState, sat: &Saturation, dt: f32) -> ControlInputs {
        match self {
            Self::StateFeedback(c) => c.step(sp, x, sat, dt),
            Self::Pid(c) => c.step(sp, x, sat, dt),
        }
    }
}

/// The "+" quad: its controller, the model its laws are designed on
/// (MDL_*), its mixer and ESCs.
#[derive(Clone, Debug)]
pub struct PlusChain {
    controller: PlusController,
    pending: Option<(PlusLaw, PlusModel, OutputStage)>,
    model: PlusModel,
    output: OutputStage,
    /// The last sample's outputs: rotor thrusts (the TV-LQR's rotor
    /// momentum) and saturation (the integrators hold on it).
    last: Outputs,
    /// Its rotors and ESCs (the mixer is rebuilt when d/b changes).
    airframe: Airframe,
    /// The yaw command shaped for the rotors' spin-up.
    spin_up: SpinUpFilter,
}

/// What the "+" quad's chain takes from the model parameters.
#[derive(Clone, Copy, Debug)]
struct PlusModel {
    attitude: AttitudeParams<f32>,
    rotor_momentum_per_speed: [f32; 4],
    thrust_coeff: f32,
    yaw_per_thrust_m: f32,
}

impl PlusModel {
    fn spin_up_alpha(&self) -> f32 {
        common::design::attitude::spin_up_alpha(self.attitude.yaw_reaction_s, self.attitude.sample_time_s)
    }

    fn of(af: &Airframe, ps: &ParamSet) -> Self {
        let mut momentum = [0.0; 4];
        for (m, r) in momentum.iter_mut().zip(af.rotors()) {
            *m = r.spin.sign_z_frd() as f32 * ps.f32(common::param::MDL_JR);
        }
        Self {
            attitude: params::model(ps, af.sample_time_s as f32),
            rotor_momentum_per_speed: momentum,
            thrust_coeff: ps.f32(common::param::MDL_KT),
            yaw_per_thrust_m: params::yaw_per_thrust_m(ps),
        }
    }
}

impl PlusChain {
    pub fn new(af: &Airframe, ps: &ParamSet) -> Self {
        let model = PlusModel::of(af, ps);
        Self {
            controller: PlusController::Pid(CascadedPid::new(params::pid_config(ps, &model.attitude))),
            pending: None,
            model,
            // A stored model whose allocation fails is refused by the retune
            // that follows; until then the airframe's own.
            output: OutputStage::with_yaw_per_thrust(af, model.yaw_per_thrust_m)
                .unwrap_or_else(|| OutputStage::new(af)),
            last: Outputs::default(),
            airframe: *af,
            spin_up: SpinUpFilter::new(model.spin_up_alpha()),
        }
    }
}

impl ControlChain for PlusChain {
    fn retune(&mut self, ps: &ParamSet) -> Result<(), ParamError> {
        let model = PlusModel::of(&self.airframe, ps);
        let output = OutputStage::with_yaw_per_thrust(&self.airframe, model.yaw_per_thrust_m)
            .ok_or(ParamError::Inconsistent("MDL_KD / MDL_KT: the mixer has no allocation for this yaw per thrust"))?;
        self.pending = Some((params::plus_law(ps, &model.attitude)?, model, output));
        Ok(())
    }

    fn apply_pending(&mut self, same: bool) {
        let Some((law, model, output)) = self.pending.take() else { return };
        self.output = output;
        self.model = model;
        // Its state carries over: the rotors are where they are.
        self.spin_up.set_alpha(model.spin_up_alpha());
        match (law, &mut self.controller) {
            // New gains, same integrator: no bump when tuning in flight.
            (PlusLaw::StateFeedback(gains, integral), PlusController::StateFeedback(sf)) if same => {
                let integrator_kept = sf.clone();
                *sf = StateFeedback::new(gains, integral);
                sf.take_integrator_from(&integrator_kept);
            }
            // Built in place, arm by arm: moving the whole law into
            // `PlusController::new` costs the Due 0.6 KB of flash.
            (PlusLaw::StateFeedback(gains, integral), c) => {
                *c = PlusController::StateFeedback(StateFeedback::new(gains, integral));
            }
            (PlusLaw::Pid(config), PlusController::Pid(pid)) if same => pid.set_config(config),
            (PlusLaw::Pid(config), c) => *c = PlusController::Pid(CascadedPid::new(config)),
        }
    }

    fn reset(&mut self) {
        self.spin_up.reset();
        match &mut self.controller {
            PlusController::StateFeedback(c) => c.reset(),
            PlusController::Pid(c) => c.reset(),
        }
    }

    fn run(&mut self, i: &ChainInput<'_>) -> ChainOutput {
        let rotor_momentum: f32 = (0..4)
            .map(|k| {
                self.model.rotor_momentum_per_speed[k]
                    * libm::sqrtf(self.last.rotor_thrust_n[k].max(0.0) / self.model.thrust_coeff)
            })
            .sum();
        let e = &i.estimate.euler;
        let x = AttitudeState {
            euler_rad: [e.roll_rad, e.pitch_rad, e.yaw_rad],
            rate_frd_rad_s: i.estimate.rate_frd_rad_s,
            rotor_momentum_z: rotor_momentum,
        };
        let sat = self.last.saturation;
        let mut u = [0.0; 3];
        // Without an attitude (the IMU failed) no control input: the
        // vehicle flies on its collective while the failsafe descends.
        if i.armed && i.imu_ok {
            u = self.controller.step(i.setpoint, &x, &sat, i.dt_s);
        }
        if !u.iter().all(|v| v.is_finite()) {
            u = [0.0; 3];
        }
        let mut shaped = u;
        shaped[2] = if i.armed { self.spin_up.shape(u[2], axis_saturated(&sat, 2)) } else { 0.0 };
        self.last = self.output.run(i.armed, i.setpoint.thrust, shaped);
        // Only a law that models its motors pays for the unmixing.
        if i.armed && i.imu_ok && self.controller.models_motors() {
            let mut achieved = self.output.achieved(&self.last);
            // The law models the torque its command makes: the filter's input.
            achieved[2] = self.spin_up.command_of(achieved[2]);
            self.controller.applied(achieved);
        }
        ChainOutput { outputs: self.last, control: u, scheduled_set: None }
    }
}

/// The thrust-vectoring quad: the scheduled LQR with its gain table, its
/// ESCs and tilt servos.
#[derive(Clone, Debug)]
pub struct TiltChain {
    controller: ScheduledLqr,
    pending: Option<Switching>,
    output: TiltOutputStage,
}

impl TiltChain {
    pub fn new(af: &TiltAirframe, controller: ScheduledLqr) -> Self {
        Self { controller, pending: None, output: TiltOutputStage::new(af) }
    }
}

impl ControlChain for TiltChain {
    fn retune(&mut self, ps: &ParamSet) -> Result<(), ParamError> {
        self.pending = Some(params::switching(ps)?);
        Ok(())
    }

    fn apply_pending(&mut self, _same: bool) {
        if let Some(s) = self.pending.take() {
            self.controller.set_switching(s);
        }
    }

    fn reset(&mut self) {
        self.controller.reset();
    }

    fn run(&mut self, i: &ChainInput<'_>) -> ChainOutput {
        let x_ref = scheduled::reference_from_frd(i.setpoint);
        // Without an attitude (the IMU failed) the law runs open loop, on
        // the equilibrium of the set nearest the reference, as the "+" quad
        // flies on with no control input.
        let x = match i.imu_ok {
            true => scheduled::state_from_frd(i.estimate.rate_frd_rad_s, i.estimate.euler),
            false => x_ref,
        };
        let cmd = if i.armed { self.controller.step(&x, &x_ref) } else { Default::default() };
        let scheduled_set = self.controller.active().filter(|_| i.armed).map(|j| (j + 1) as u8);
        // The table's speeds hold the vehicle at THR_HOVER; thrust goes with
        // the square of speed.
        let scale = libm::sqrtf((i.setpoint.thrust / i.thrust_hover).max(0.0));
        ChainOutput { outputs: self.output.run(i.armed, &cmd, scale), control: [0.0; 3], scheduled_set }
    }
}

/// The chain a core flies: one of the airframes'.
// No heap on the vehicle: the larger variant lives in place.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Chain {
    Plus(PlusChain),
    Tilt(TiltChain),
}

/// Each method hands the call to the airframe's chain (a match, not a
/// vtable: the firmware inlines it).
macro_rules! each {
    ($self:ident, $c:ident => $call:expr) => {
        match $self {
            Chain::Plus($c) => $call,
            Chain::Tilt($c) => $call,
        }
    };
}

impl ControlChain for Chain {
    fn retune(&mut self, ps: &ParamSet) -> Result<(), ParamError> {
        each!(self, c => c.retune(ps))
    }
    fn apply_pending(&mut self, same: bool) {
        each!(self, c => c.apply_pending(same))
    }
    fn reset(&mut self) {
        each!(self, c => c.reset())
    }
    fn run(&mut self, input: &ChainInput<'_>) -> ChainOutput {
        each!(self, c => c.run(input))
    }
}

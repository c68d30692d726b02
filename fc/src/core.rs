//! `FlightCore`: one fixed-rate step of the flight controller.
//!
//! `step` runs sensor -> estimator -> commander -> controller -> mixer at
//! the airframe's sample time (10 ms). It allocates nothing and reads no
//! clock: time comes in [`StepInput`]. Setpoints and commands arrive through
//! the methods below, called by the MAVLink endpoint or the RC path between
//! steps. Parameter changes are validated by [`FlightCore::prepare`] (which
//! also computes the new gains) and take effect at the next step.
//!
//! Two airframes: the "+" quad (pole placement, LQR, TV-LQR or PID, then the
//! mixer) and the thrust-vectoring quad of document 001 (the gain-scheduled
//! LQR with its table of equilibria, to rotor speeds and tilt servos).

use crate::commander::Source;
use crate::commander::arming::{self, ArmInputs, ArmRefusal, Gesture, StickGesture};
use crate::commander::failsafe::{AutoDisarm, Failsafe, FailsafeReason, age_s};
use crate::commander::rc::{RcCalibration, VALID_PULSE_US};
use crate::control::pid::{AxisPid, CascadedPid, PidConfig};
use crate::control::scheduled::{self, ScheduledLqr, Switching};
use crate::control::state_feedback::{
    Gains, IntegralAction, StateFeedback, lqr_gains, pole_placement_gains, tvlqr_gains,
};
use crate::control::{AttitudeSetpoint, AttitudeState, ControlInputs};
use crate::estimate::{AttitudeEstimate, Mahony};
use crate::hal::{ImuReading, RcFrame, SensorFault};
use crate::mixer::{OutputStage, Outputs, TiltOutputStage};
use common::airframe::Airframe;
use common::design::attitude::{AttitudeParams, LqrWeights};
use common::design::sylvester::SecondOrder;
use common::frame::{Euler, Quat, wrap_pi};
use common::param::{self as p, ParamError, ParamSet, controller};
use common::plant::tiltrotor::TiltAirframe;

const DEG: f32 = core::f32::consts::PI / 180.0;

/// Consecutive failed IMU reads (10 ms each) before the IMU counts as failed.
const IMU_FAULT_SAMPLES: u32 = 10;

/// On the ground: the thrust setpoint below this fraction of hover (in the
/// air that much less thrust than weight is a fall, and the accelerometer
/// reads well under 1 g), the specific force within this band of 1 g, and
/// the body rates below this.
const LANDED_THRUST_PER_HOVER: f32 = 0.5;
const LANDED_ACCEL_BAND_M_S2: f32 = 2.0;
const LANDED_RATE_MAX_RAD_S: f32 = 0.5;
const G_M_S2: f32 = 9.80665;

/// One step's inputs.
#[derive(Clone, Copy, Debug)]
pub struct StepInput {
    pub time_us: u64,
    pub imu: Result<ImuReading, SensorFault>,
    /// A new RC frame, if one arrived.
    pub rc: Option<RcFrame>,
}

/// Limits and settings read from parameters (typed, not looked up by name).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tuning {
    angle_max_rad: f32,
    rate_max_rad_s: f32,
    yaw_rate_max_rad_s: f32,
    arm_max_tilt_rad: f32,
    arm_thrust_max: f32,
    fs_rc_timeout_s: f32,
    fs_gcs_timeout_s: f32,
    fs_gcs_enable: bool,
    fs_descent_thrust: f32,
    fs_descent_time_s: f32,
    offboard_loss_s: f32,
    disarm_preflight_s: f32,
    disarm_land_s: f32,
    rc_map: [usize; 4],
    rc: RcCalibration,
    est_kp: f32,
    est_kp_ground: f32,
    est_ki: f32,
    thrust_hover: f32,
}

/// A validated parameter set with the gains it implies, ready to apply.
#[derive(Clone, Debug)]
pub struct Prepared {
    ctrl_type: i32,
    law: Law,
    tuning: Tuning,
}

/// The control law a parameter set selects, designed.
// No heap on the vehicle: the larger variants live in place.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Law {
    StateFeedback(Gains, IntegralAction),
    Pid(PidConfig),
    Scheduled(Switching),
}

/// The "+" quad's controller.
// No heap on the vehicle: the larger variant lives in place.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Controller {
    StateFeedback(StateFeedback),
    Pid(CascadedPid),
}

/// The airframe's control chain: its controller and what the controller's
/// output drives. Each airframe holds only the laws it can fly.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Craft {
    /// The "+" quad: its controller, the model its laws are designed on,
    /// its mixer and ESCs.
    Plus {
        controller: Controller,
        attitude_params: AttitudeParams<f32>,
        output: OutputStage,
        rotor_momentum_per_speed: [f32; 4],
        thrust_coeff: f32,
    },
    /// The thrust-vectoring quad: the scheduled LQR with its gain table,
    /// its ESCs and tilt servos.
    Tilt { controller: ScheduledLqr, output: TiltOutputStage },
}

/// Something the operator should be told (sent as STATUSTEXT).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoreEvent {
    Armed,
    Disarmed,
    FailsafeEntered(FailsafeReason),
    FailsafeCleared,
    AutoDisarmed(AutoDisarm),
    ImuFault,
    ArmRefused(ArmRefusal),
}

/// What the vehicle reports about itself.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Telemetry {
    pub time_us: u64,
    pub estimate: AttitudeEstimate,
    pub setpoint: AttitudeSetpoint,
    pub control: ControlInputs,
    pub outputs: Outputs,
    pub armed: bool,
    pub failsafe: Option<Failsafe>,
    pub imu_healthy: bool,
    pub aligned: bool,
    pub controller: i32,
    pub source: Source,
    pub imu_faults: u32,
    /// The scheduled LQR's active gain set, 1-based as in Table 1.
    pub scheduled_set: Option<u8>,
}

/// A setpoint from SET_ATTITUDE_TARGET; `None` fields are ignored (type_mask).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OffboardSetpoint {
    pub attitude: Option<Quat<f32>>,
    pub body_rate_rad_s: [Option<f32>; 3],
    pub thrust: Option<f32>,
}

/// Why a disarm was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisarmRefusal {
    ThrustNotLow,
}

/// The flight controller's core state.
#[derive(Clone, Debug)]
pub struct FlightCore {
    craft: Craft,
    sample_time_s: f32,
    tuning: Tuning,
    ctrl_type: i32,
    pending: Option<Prepared>,
    estimator: Mahony,
    setpoint: AttitudeSetpoint,
    source: Source,
    source_time_us: Option<u64>,
    last_rc_us: Option<u64>,
    last_gcs_heartbeat_us: Option<u64>,
    rc_gesture: StickGesture,
    /// The newest RC_CHANNELS_OVERRIDE frame, taken at the next sample.
    rc_override: Option<RcFrame>,
    armed: bool,
    armed_us: u64,
    /// Whether the vehicle has left the ground since it armed.
    took_off: bool,
    /// Since when the vehicle has been on the ground, at rest.
    landed_since_us: Option<u64>,
    failsafe: Option<Failsafe>,
    imu_fail_count: u32,
    imu_faults: u32,
    telemetry: Telemetry,
    events: [Option<CoreEvent>; 8],
}

fn tuning_from(ps: &ParamSet) -> Tuning {
    let ch = |id| (ps.i32(id).clamp(1, 6) - 1) as usize;
    Tuning {
        angle_max_rad: ps.f32(p::ATT_ANG_MAX) * DEG,
        rate_max_rad_s: ps.f32(p::ATT_RATE_MAX) * DEG,
        yaw_rate_max_rad_s: ps.f32(p::ATT_YRATE_MAX) * DEG,
        arm_max_tilt_rad: ps.f32(p::ARM_MAX_TILT) * DEG,
        arm_thrust_max: ps.f32(p::ARM_THR_MAX),
        fs_rc_timeout_s: ps.f32(p::FS_RC_TIMEOUT),
        fs_gcs_timeout_s: ps.f32(p::FS_GCS_TIMEOUT),
        fs_gcs_enable: ps.i32(p::FS_GCS_ENABLE) != 0,
        fs_descent_thrust: ps.f32(p::FS_DESC_THR) * ps.f32(p::THR_HOVER),
        fs_descent_time_s: ps.f32(p::FS_DESC_TIME),
        offboard_loss_s: ps.f32(p::COM_OF_LOSS_T),
        disarm_preflight_s: ps.f32(p::COM_DISARM_PRFLT),
        disarm_land_s: ps.f32(p::COM_DISARM_LAND),
        rc_map: [ch(p::RC_MAP_ROLL), ch(p::RC_MAP_PITCH), ch(p::RC_MAP_THR), ch(p::RC_MAP_YAW)],
        rc: RcCalibration {
            min_us: ps.f32(p::RC_MIN_US),
            max_us: ps.f32(p::RC_MAX_US),
            deadband_us: ps.f32(p::RC_DZ_US),
        },
        est_kp: ps.f32(p::EST_KP),
        est_kp_ground: ps.f32(p::EST_KP_GND),
        est_ki: ps.f32(p::EST_KI),
        thrust_hover: ps.f32(p::THR_HOVER),
    }
}

fn switching_from(ps: &ParamSet) -> Switching {
    Switching {
        rho2: ps.f32(p::SCHED_RHO2),
        margin: ps.f32(p::SCHED_MARGIN),
        dwell_samples: ps.i32(p::SCHED_DWELL).max(1) as u32,
    }
}

impl FlightCore {
    /// The "+" quad.
    pub fn new(af: &Airframe, params: &ParamSet) -> Result<Self, ParamError> {
        let attitude_params = AttitudeParams::from_airframe(af);
        let mut momentum = [0.0; 4];
        for (m, r) in momentum.iter_mut().zip(af.rotors()) {
            *m = (r.spin.sign_z_frd() * af.rotor_inertia_kg_m2) as f32;
        }
        let craft = Craft::Plus {
            controller: Controller::Pid(CascadedPid::new(pid_config(params, &attitude_params))),
            attitude_params,
            output: OutputStage::new(af),
            rotor_momentum_per_speed: momentum,
            thrust_coeff: af.thrust_coeff_n_s2_rad2 as f32,
        };
        Self::with(craft, af.sample_time_s as f32, params)
    }

    /// The thrust-vectoring quad, flown by the scheduled LQR with its gain
    /// table (designed on the host, loaded as data). CTRL_TYPE must be 4.
    pub fn new_tilt(af: &TiltAirframe, controller: ScheduledLqr, params: &ParamSet) -> Result<Self, ParamError> {
        let craft = Craft::Tilt { controller, output: TiltOutputStage::new(af) };
        Self::with(craft, af.sample_time_s as f32, params)
    }

    fn with(craft: Craft, sample_time_s: f32, params: &ParamSet) -> Result<Self, ParamError> {
        let mut core = Self {
            craft,
            sample_time_s,
            tuning: tuning_from(params),
            ctrl_type: -1,
            pending: None,
            estimator: Mahony::new(params.f32(p::EST_KP), params.f32(p::EST_KP_GND), params.f32(p::EST_KI)),
            setpoint: AttitudeSetpoint::default(),
            source: Source::None,
            source_time_us: None,
            last_rc_us: None,
            last_gcs_heartbeat_us: None,
            rc_gesture: StickGesture::default(),
            rc_override: None,
            armed: false,
            armed_us: 0,
            took_off: false,
            landed_since_us: None,
            failsafe: None,
            imu_fail_count: 0,
            imu_faults: 0,
            telemetry: Telemetry::default(),
            events: [None; 8],
        };
        let prepared = core.prepare(params)?;
        core.apply(prepared);
        Ok(core)
    }

    pub fn sample_time_s(&self) -> f32 {
        self.sample_time_s
    }

    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Validate a parameter set and compute its gains, without applying it.
    pub fn prepare(&self, ps: &ParamSet) -> Result<Prepared, ParamError> {
        let ctrl_type = ps.i32(p::CTRL_TYPE);
        if self.armed && self.ctrl_type >= 0 && ctrl_type != self.ctrl_type {
            return Err(ParamError::Locked("CTRL_TYPE changes only while disarmed"));
        }
        p::check_consistency(ps)?;
        let ap = match (&self.craft, ctrl_type) {
            (Craft::Tilt { .. }, controller::SCHEDULED) => {
                return Ok(Prepared { ctrl_type, law: Law::Scheduled(switching_from(ps)), tuning: tuning_from(ps) });
            }
            (Craft::Tilt { .. }, _) => {
                return Err(ParamError::Locked("quad-tilt flies only 4, scheduled LQR"));
            }
            (Craft::Plus { .. }, controller::SCHEDULED) => {
                return Err(ParamError::Locked("4 (scheduled LQR) is quad-tilt's"));
            }
            (Craft::Plus { attitude_params, .. }, _) => attitude_params,
        };
        let law = if ctrl_type == controller::PID {
            Law::Pid(pid_config(ps, ap))
        } else {
            let w = LqrWeights {
                q_angle: ps.f32(p::LQR_Q_ANG),
                q_rate: ps.f32(p::LQR_Q_RATE),
                r: ps.f32(p::LQR_R),
                r_yaw: ps.f32(p::LQR_R_YAW),
            };
            let poles = SecondOrder { omega_n_rad_s: ps.f32(p::PP_OMEGA_N) as f64, zeta: ps.f32(p::PP_ZETA) as f64 };
            let gains = match ctrl_type {
                controller::LQR => lqr_gains(ap, w),
                controller::TVLQR => tvlqr_gains(ap, w),
                _ => pole_placement_gains(ap, poles),
            }
            .map_err(|_| ParamError::DesignFailed)?;
            let integral = IntegralAction {
                enabled: ps.i32(p::CTRL_INT_EN) != 0,
                rate_per_s: ps.f32(p::CTRL_INT_RATE),
                max: ps.f32(p::CTRL_INT_MAX),
            };
            Law::StateFeedback(gains, integral)
        };
        Ok(Prepared { ctrl_type, law, tuning: tuning_from(ps) })
    }

    /// Apply a prepared set at the next step boundary.
    pub fn schedule(&mut self, prepared: Prepared) {
        self.pending = Some(prepared);
    }

    fn apply(&mut self, pr: Prepared) {
        let same = pr.ctrl_type == self.ctrl_type;
        match (pr.law, &mut self.craft) {
            // New gains, same integrator: no bump when tuning in flight.
            (Law::StateFeedback(gains, integral), Craft::Plus { controller: Controller::StateFeedback(sf), .. })
                if same =>
            {
                let integrator_kept = sf.clone();
                *sf = StateFeedback::new(gains, integral);
                sf.take_integrator_from(&integrator_kept);
            }
            (Law::StateFeedback(gains, integral), Craft::Plus { controller, .. }) => {
                *controller = Controller::StateFeedback(StateFeedback::new(gains, integral));
            }
            (Law::Pid(config), Craft::Plus { controller: Controller::Pid(pid), .. }) if same => pid.set_config(config),
            (Law::Pid(config), Craft::Plus { controller, .. }) => {
                *controller = Controller::Pid(CascadedPid::new(config))
            }
            (Law::Scheduled(switching), Craft::Tilt { controller, .. }) => controller.set_switching(switching),
            // `prepare` gives each airframe only its own laws.
            (_, _) => {}
        }
        self.ctrl_type = pr.ctrl_type;
        self.estimator.set_gains(pr.tuning.est_kp, pr.tuning.est_kp_ground, pr.tuning.est_ki);
        self.tuning = pr.tuning;
    }

    fn push_event(&mut self, e: CoreEvent) {
        if let Some(slot) = self.events.iter_mut().find(|s| s.is_none()) {
            *slot = Some(e);
        }
    }

    /// The oldest event not yet taken.
    pub fn take_event(&mut self) -> Option<CoreEvent> {
        let e = self.events[0].take();
        self.events.rotate_left(1);
        e
    }

    fn link_up(&self, now_us: u64) -> bool {
        age_s(now_us, self.last_gcs_heartbeat_us) < self.tuning.fs_gcs_timeout_s
            || age_s(now_us, self.last_rc_us) < self.tuning.fs_rc_timeout_s
    }

    /// Try to arm; on success the yaw setpoint holds the current heading.
    pub fn arm(&mut self, now_us: u64) -> Result<(), ArmRefusal> {
        if self.armed {
            return Err(ArmRefusal::AlreadyArmed);
        }
        let e = self.estimator.estimate().euler;
        let tilt = libm::acosf((libm::cosf(e.roll_rad) * libm::cosf(e.pitch_rad)).clamp(-1.0, 1.0));
        let inputs = ArmInputs {
            imu_healthy: self.imu_fail_count == 0,
            aligned: self.estimator.aligned(),
            tilt_rad: tilt,
            max_tilt_rad: self.tuning.arm_max_tilt_rad,
            thrust: self.setpoint.thrust,
            max_thrust: self.tuning.arm_thrust_max,
            link_up: self.link_up(now_us),
            failsafe: self.failsafe.is_some(),
        };
        if let Err(r) = arming::check(&inputs) {
            self.push_event(CoreEvent::ArmRefused(r));
            return Err(r);
        }
        self.armed = true;
        self.armed_us = now_us;
        self.took_off = false;
        self.setpoint.euler_rad = [0.0, 0.0, e.yaw_rad];
        self.setpoint.rate_frd_rad_s = [0.0; 3];
        self.reset_controller();
        self.push_event(CoreEvent::Armed);
        Ok(())
    }

    /// Disarm; without `force` only when the thrust setpoint is low.
    pub fn disarm(&mut self, force: bool) -> Result<(), DisarmRefusal> {
        if !self.armed {
            return Ok(());
        }
        if !force && self.setpoint.thrust > self.tuning.arm_thrust_max && self.failsafe.is_none() {
            return Err(DisarmRefusal::ThrustNotLow);
        }
        self.armed = false;
        self.failsafe = None;
        // A new flight starts from no thrust and no source, whatever the
        // last flight's asked: a setpoint must come again after arming.
        self.setpoint.thrust = 0.0;
        self.setpoint.rate_frd_rad_s = [0.0; 3];
        self.source = Source::None;
        self.push_event(CoreEvent::Disarmed);
        Ok(())
    }

    fn reset_controller(&mut self) {
        match &mut self.craft {
            Craft::Plus { controller: Controller::StateFeedback(c), .. } => c.reset(),
            Craft::Plus { controller: Controller::Pid(c), .. } => c.reset(),
            Craft::Tilt { controller, .. } => controller.reset(),
        }
    }

    fn auto_disarm(&mut self, why: AutoDisarm) {
        self.push_event(CoreEvent::AutoDisarmed(why));
        let _ = self.disarm(true);
    }

    pub fn gcs_heartbeat(&mut self, now_us: u64) {
        self.last_gcs_heartbeat_us = Some(now_us);
    }

    fn take_source(&mut self, source: Source, now_us: u64) {
        self.source = source;
        self.source_time_us = Some(now_us);
    }

    /// SET_ATTITUDE_TARGET. Non-finite fields are refused (the previous
    /// setpoint stays); returns whether it was taken.
    pub fn offboard_setpoint(&mut self, now_us: u64, sp: OffboardSetpoint) -> bool {
        if let Some(q) = sp.attitude {
            let n = q.norm();
            if !(n > 0.5 && n < 1.5) {
                return false;
            }
        }
        if sp.body_rate_rad_s.iter().flatten().any(|v| !v.is_finite()) || sp.thrust.is_some_and(|t| !t.is_finite()) {
            return false;
        }
        if let Some(q) = sp.attitude {
            let e = q.normalized().to_euler();
            self.setpoint.euler_rad = [e.roll_rad, e.pitch_rad, e.yaw_rad];
        }
        for i in 0..3 {
            self.setpoint.rate_frd_rad_s[i] = sp.body_rate_rad_s[i].unwrap_or(0.0);
        }
        if let Some(t) = sp.thrust {
            self.setpoint.thrust = t.clamp(0.0, 1.0);
        }
        self.take_source(Source::Offboard, now_us);
        true
    }

    /// MANUAL_CONTROL: x pitch (forward = nose down), y roll, z thrust
    /// (0..1000), r yaw rate, each -1000..1000.
    pub fn manual_control(&mut self, now_us: u64, x: i16, y: i16, z: i16, r: i16) {
        let s = |v: i16| (v as f32 / 1000.0).clamp(-1.0, 1.0);
        self.stick_setpoint(s(y), s(x), s(z).max(0.0), s(r));
        self.take_source(Source::Manual, now_us);
    }

    fn stick_setpoint(&mut self, roll: f32, pitch_forward: f32, throttle: f32, yaw: f32) {
        self.setpoint.euler_rad[0] = roll * self.tuning.angle_max_rad;
        self.setpoint.euler_rad[1] = -pitch_forward * self.tuning.angle_max_rad;
        self.setpoint.rate_frd_rad_s = [0.0, 0.0, yaw * self.tuning.yaw_rate_max_rad_s];
        self.setpoint.thrust = throttle;
    }

    /// RC_CHANNELS_OVERRIDE: checked now, taken at the next sample (the
    /// newest of those that arrive between two samples), as a receiver's
    /// frame is. Returns false if a mapped channel has no valid pulse.
    pub fn rc_override(&mut self, frame: &RcFrame) -> bool {
        if self.sticks(frame).is_none() {
            return false;
        }
        self.rc_override = Some(*frame);
        true
    }

    /// The frame's sticks (roll, pitch, throttle, yaw) through the mapping
    /// and calibration; `None` if a mapped channel has no valid pulse.
    fn sticks(&self, frame: &RcFrame) -> Option<[f32; 4]> {
        let t = &self.tuning;
        let mut sticks = [0.0f32; 4];
        for (k, &ch) in t.rc_map.iter().enumerate() {
            let pulse = frame.pulses_us[ch] as f32;
            if !VALID_PULSE_US.contains(&pulse) {
                return None;
            }
            sticks[k] = if k == 2 { t.rc.throttle(pulse) } else { t.rc.stick(pulse) };
        }
        Some(sticks)
    }

    /// One RC frame, once per sample at most.
    fn rc_frame(&mut self, now_us: u64, frame: &RcFrame) {
        let Some(sticks) = self.sticks(frame) else { return };
        self.last_rc_us = Some(now_us);
        let max_gap_us = (self.tuning.fs_rc_timeout_s * 1e6) as u64;
        if let Some(g) = self.rc_gesture.update(sticks[2], sticks[3], now_us, max_gap_us) {
            match g {
                Gesture::Arm => {
                    let _ = self.arm(now_us);
                }
                Gesture::Disarm => {
                    let _ = self.disarm(false);
                }
            }
        }
        self.stick_setpoint(sticks[0], sticks[1], sticks[2], sticks[3]);
        self.take_source(Source::Rc, now_us);
    }

    /// Whether the vehicle sits on the ground: commanded well under hover,
    /// and the IMU at rest under gravity.
    fn on_ground(&self, imu: &Result<ImuReading, SensorFault>) -> bool {
        let Ok(r) = imu else { return false };
        let norm = |v: &[f32; 3]| libm::sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        self.setpoint.thrust < LANDED_THRUST_PER_HOVER * self.tuning.thrust_hover
            && (norm(&r.accel_frd_m_s2) - G_M_S2).abs() < LANDED_ACCEL_BAND_M_S2
            && norm(&r.gyro_frd_rad_s) < LANDED_RATE_MAX_RAD_S
    }

    /// The automatic disarms of a vehicle armed on the ground.
    fn update_ground(&mut self, now_us: u64, imu: &Result<ImuReading, SensorFault>) {
        if !self.armed {
            self.landed_since_us = None;
            return;
        }
        let t = self.tuning;
        if self.on_ground(imu) {
            self.landed_since_us.get_or_insert(now_us);
        } else {
            self.landed_since_us = None;
            if self.setpoint.thrust >= LANDED_THRUST_PER_HOVER * t.thrust_hover {
                self.took_off = true;
            }
        }
        let landed_s = age_s(now_us, self.landed_since_us);
        if self.failsafe.is_some() {
            return;
        }
        if self.took_off && landed_s.is_finite() && landed_s >= t.disarm_land_s {
            self.auto_disarm(AutoDisarm::Landed);
        } else if !self.took_off && landed_s.is_finite() && landed_s >= t.disarm_preflight_s {
            self.auto_disarm(AutoDisarm::NoTakeoff);
        }
    }

    fn update_failsafe(&mut self, now_us: u64) {
        if !self.armed {
            self.failsafe = None;
            return;
        }
        let t = self.tuning;
        let source_age = age_s(now_us, self.source_time_us.filter(|&s| s >= self.armed_us));
        // Flying on RC, the pilot has the vehicle whatever the ground
        // station does; on its setpoints or none, it needs the ground station.
        let lost = match self.source {
            Source::Rc if source_age > t.fs_rc_timeout_s => Some(FailsafeReason::RcLoss),
            s if s != Source::Rc
                && t.fs_gcs_enable
                && age_s(now_us, self.last_gcs_heartbeat_us) > t.fs_gcs_timeout_s =>
            {
                Some(FailsafeReason::GcsLoss)
            }
            s if s.from_ground_station() && source_age > t.offboard_loss_s => Some(FailsafeReason::OffboardLoss),
            _ => None,
        };
        let lost = if self.imu_fail_count >= IMU_FAULT_SAMPLES { Some(FailsafeReason::ImuFault) } else { lost };
        match (self.failsafe, lost) {
            (None, Some(reason)) => {
                self.failsafe = Some(Failsafe { reason, since_us: now_us });
                self.push_event(CoreEvent::FailsafeEntered(reason));
                // On the ground there is nothing to descend from.
                if self.landed_since_us.is_some() {
                    self.auto_disarm(AutoDisarm::FailsafeOnGround);
                    return;
                }
            }
            // Cleared only by a fresh setpoint from a working link.
            (Some(fs), None) if self.source_time_us.is_some_and(|t| t > fs.since_us) => {
                self.failsafe = None;
                self.push_event(CoreEvent::FailsafeCleared);
            }
            _ => {}
        }
        if let Some(fs) = self.failsafe
            && fs.descent_over(now_us, t.fs_descent_time_s)
        {
            self.auto_disarm(AutoDisarm::DescentOver);
        }
    }

    /// The setpoint in force this step: limits applied, failsafe override.
    fn effective_setpoint(&mut self) -> AttitudeSetpoint {
        let t = self.tuning;
        // Yaw rate setpoints move the yaw setpoint (heading hold otherwise).
        let yaw_rate = self.setpoint.rate_frd_rad_s[2].clamp(-t.yaw_rate_max_rad_s, t.yaw_rate_max_rad_s);
        if self.armed {
            self.setpoint.euler_rad[2] = wrap_pi(self.setpoint.euler_rad[2] + yaw_rate * self.sample_time_s);
        }
        let mut sp = self.setpoint;
        sp.euler_rad[0] = sp.euler_rad[0].clamp(-t.angle_max_rad, t.angle_max_rad);
        sp.euler_rad[1] = sp.euler_rad[1].clamp(-t.angle_max_rad, t.angle_max_rad);
        sp.rate_frd_rad_s[0] = sp.rate_frd_rad_s[0].clamp(-t.rate_max_rad_s, t.rate_max_rad_s);
        sp.rate_frd_rad_s[1] = sp.rate_frd_rad_s[1].clamp(-t.rate_max_rad_s, t.rate_max_rad_s);
        sp.rate_frd_rad_s[2] = yaw_rate;
        if self.failsafe.is_some() {
            sp = AttitudeSetpoint {
                euler_rad: [0.0, 0.0, sp.euler_rad[2]],
                rate_frd_rad_s: [0.0; 3],
                thrust: t.fs_descent_thrust,
            };
        }
        sp
    }

    /// One control sample.
    pub fn step(&mut self, input: &StepInput) -> Outputs {
        if let Some(pr) = self.pending.take() {
            self.apply(pr);
        }
        let now = input.time_us;
        let dt = self.sample_time_s;
        // At most one RC frame per sample: the receiver's, else the newest override.
        let override_frame = self.rc_override.take();
        if let Some(frame) = input.rc.or(override_frame) {
            self.rc_frame(now, &frame);
        }
        match input.imu {
            Ok(r) if r.gyro_frd_rad_s.iter().chain(&r.accel_frd_m_s2).all(|v| v.is_finite()) => {
                self.imu_fail_count = 0;
                self.estimator.update(r.gyro_frd_rad_s, r.accel_frd_m_s2, dt, self.armed);
            }
            _ => {
                self.imu_fail_count = self.imu_fail_count.saturating_add(1);
                if self.imu_fail_count == IMU_FAULT_SAMPLES {
                    self.imu_faults += 1;
                    self.push_event(CoreEvent::ImuFault);
                }
            }
        }
        self.update_ground(now, &input.imu);
        self.update_failsafe(now);
        let sp = self.effective_setpoint();
        let est = *self.estimator.estimate();
        let imu_ok = self.imu_fail_count < IMU_FAULT_SAMPLES;
        let mut u = [0.0; 3];
        let mut scheduled_set = None;
        let outputs = match &mut self.craft {
            Craft::Tilt { controller, output } => {
                let x_ref = scheduled::reference_from_frd(&sp);
                // Without an attitude (the IMU failed) the law runs open
                // loop, on the equilibrium of the set nearest the reference,
                // as the "+" quad flies on with no control input.
                let x = match imu_ok {
                    true => scheduled::state_from_frd(est.rate_frd_rad_s, est.euler),
                    false => x_ref,
                };
                let cmd = if self.armed { controller.step(&x, &x_ref) } else { Default::default() };
                scheduled_set = controller.active().filter(|_| self.armed).map(|j| (j + 1) as u8);
                // The table's speeds hold the vehicle at THR_HOVER; thrust
                // goes with the square of speed.
                let scale = libm::sqrtf((sp.thrust / self.tuning.thrust_hover).max(0.0));
                output.run(self.armed, &cmd, scale)
            }
            Craft::Plus { controller, output, rotor_momentum_per_speed, thrust_coeff, .. } => {
                let rotor_momentum: f32 = (0..4)
                    .map(|i| {
                        let f = self.telemetry.outputs.rotor_thrust_n[i].max(0.0);
                        rotor_momentum_per_speed[i] * libm::sqrtf(f / *thrust_coeff)
                    })
                    .sum();
                let x = AttitudeState {
                    euler_rad: [est.euler.roll_rad, est.euler.pitch_rad, est.euler.yaw_rad],
                    rate_frd_rad_s: est.rate_frd_rad_s,
                    rotor_momentum_z: rotor_momentum,
                };
                let sat = self.telemetry.outputs.saturation;
                if self.armed && imu_ok {
                    u = match controller {
                        Controller::StateFeedback(c) => c.step(&sp, &x, &sat, dt),
                        Controller::Pid(c) => c.step(&sp, &x, &sat, dt),
                    };
                }
                if !u.iter().all(|v| v.is_finite()) {
                    u = [0.0; 3];
                }
                output.run(self.armed, sp.thrust, u)
            }
        };
        self.telemetry = Telemetry {
            time_us: now,
            estimate: est,
            setpoint: sp,
            control: u,
            outputs,
            armed: self.armed,
            failsafe: self.failsafe,
            imu_healthy: imu_ok,
            aligned: self.estimator.aligned(),
            controller: self.ctrl_type,
            source: self.source,
            imu_faults: self.imu_faults,
            scheduled_set,
        };
        outputs
    }

    /// Start as a vehicle already in flight: the estimator aligned at
    /// `attitude` with `gyro_bias` (what the ground alignment would have
    /// found), armed, holding that attitude at `thrust`. For offline
    /// scenarios that begin in the air.
    pub fn start_in_flight(&mut self, now_us: u64, attitude: Euler<f32>, gyro_bias: [f32; 3], thrust: f32) {
        self.estimator.align_to(attitude, gyro_bias);
        self.armed = true;
        self.armed_us = now_us;
        self.took_off = true;
        self.failsafe = None;
        self.setpoint = AttitudeSetpoint {
            euler_rad: [attitude.roll_rad, attitude.pitch_rad, attitude.yaw_rad],
            rate_frd_rad_s: [0.0; 3],
            thrust,
        };
        self.take_source(Source::Offboard, now_us);
        self.last_gcs_heartbeat_us = Some(now_us);
        self.reset_controller();
    }

    /// Replace the attitude setpoint (offline scenarios).
    pub fn set_setpoint(&mut self, now_us: u64, sp: AttitudeSetpoint) {
        self.setpoint = sp;
        self.take_source(Source::Offboard, now_us);
        self.last_gcs_heartbeat_us = Some(now_us);
    }

    /// Hover thrust setting (THR_HOVER).
    pub fn thrust_hover(&self) -> f32 {
        self.tuning.thrust_hover
    }

    /// The attitude setpoint as a quaternion (ATTITUDE_TARGET).
    pub fn setpoint_quaternion(&self) -> Quat<f32> {
        let e = self.telemetry.setpoint.euler_rad;
        Quat::from_euler(Euler { roll_rad: e[0], pitch_rad: e[1], yaw_rad: e[2] })
    }
}

fn pid_config(ps: &ParamSet, ap: &AttitudeParams<f32>) -> PidConfig {
    let axis =
        |a, rp, ri, rd| AxisPid { angle_p: ps.f32(a), rate_p: ps.f32(rp), rate_i: ps.f32(ri), rate_d: ps.f32(rd) };
    let [ixx, iyy, izz] = ap.inertia_kg_m2;
    PidConfig {
        axes: [
            axis(p::ATT_ROLL_P, p::RATE_ROLL_P, p::RATE_ROLL_I, p::RATE_ROLL_D),
            axis(p::ATT_PITCH_P, p::RATE_PITCH_P, p::RATE_PITCH_I, p::RATE_PITCH_D),
            axis(p::ATT_YAW_P, p::RATE_YAW_P, p::RATE_YAW_I, p::RATE_YAW_D),
        ],
        i_max: ps.f32(p::RATE_I_MAX),
        rate_max: [ps.f32(p::ATT_RATE_MAX) * DEG, ps.f32(p::ATT_RATE_MAX) * DEG, ps.f32(p::ATT_YRATE_MAX) * DEG],
        input_per_accel: [ixx / ap.arm_length_m, iyy / ap.arm_length_m, izz],
    }
}

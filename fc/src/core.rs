//! `FlightCore`: one fixed-rate step of the flight controller.
//!
//! [`FlightCore::step`] runs the data flow of one sample at the airframe's
//! sample time (10 ms): IMU -> estimator ([`crate::estimate`]) -> commander
//! ([`crate::commander::Commander`]: arming, setpoint source, failsafes) ->
//! control chain ([`crate::chain`]: controller, mixer, ESCs and servos) ->
//! outputs. It allocates nothing and reads no clock: time comes in
//! [`StepInput`]. Setpoints and commands arrive through the methods below,
//! called by the MAVLink endpoint or the RC path between steps. Parameter
//! changes are designed by [`FlightCore::retune`] ([`crate::params`]) and
//! take effect at the next step.

pub use crate::commander::{CoreEvent, DisarmRefusal, OffboardSetpoint};

use crate::chain::{Chain, ChainInput, ControlChain, PlusChain, TiltChain};
use crate::commander::arming::ArmRefusal;
use crate::commander::failsafe::Failsafe;
use crate::commander::motor_test::{self, MotorTest, MotorTestRefusal};
use crate::commander::{Commander, Source};
use crate::control::scheduled::ScheduledLqr;
use crate::control::{AttitudeSetpoint, ControlInputs};
use crate::estimate::{AttitudeEstimate, Mahony};
use crate::hal::{ImuReading, RcFrame, SensorFault};
use crate::mixer::Outputs;
use crate::params::Tuning;
use common::airframe::Airframe;
use common::frame::{Euler, Quat};
use common::param::{self as p, ParamError, ParamSet};
use common::plant::tiltrotor::TiltAirframe;

/// One step's inputs.
#[derive(Clone, Copy, Debug)]
pub struct StepInput {
    pub time_us: u64,
    pub imu: Result<ImuReading, SensorFault>,
    /// A new RC frame, if one arrived.
    pub rc: Option<RcFrame>,
    /// The battery divider's ADC pin [V] (`None`: the board measures none).
    pub battery_pin_v: Option<f32>,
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
    /// The last good accelerometer reading (specific force, FRD; the
    /// previous one while the IMU fails).
    pub accel_frd_m_s2: [f32; 3],
    pub battery: crate::commander::battery::BatteryState,
    /// The scheduled LQR's active gain set, 1-based as in Table 1.
    pub scheduled_set: Option<u8>,
}

/// The flight controller's core: the estimator, the commander and the
/// airframe's control chain, and the parameter changes waiting for the next
/// sample.
#[derive(Clone, Debug)]
pub struct FlightCore {
    estimator: Mahony,
    commander: Commander,
    chain: Chain,
    sample_time_s: f32,
    ctrl_type: i32,
    /// Settings (and CTRL_TYPE) of a retune, in force from the next sample;
    /// the chain holds the law it designed.
    pending: Option<(i32, Tuning)>,
    motor_test: Option<MotorTest>,
    telemetry: Telemetry,
}

impl FlightCore {
    /// The "+" quad.
    pub fn new(af: &Airframe, params: &ParamSet) -> Result<Self, ParamError> {
        Self::with(Chain::Plus(PlusChain::new(af, params)), af.sample_time_s as f32, params)
    }

    /// The thrust-vectoring quad, flown by the scheduled LQR with its gain
    /// table (designed on the host, loaded as data). CTRL_TYPE must be 4.
    pub fn new_tilt(af: &TiltAirframe, controller: ScheduledLqr, params: &ParamSet) -> Result<Self, ParamError> {
        Self::with(Chain::Tilt(TiltChain::new(af, controller)), af.sample_time_s as f32, params)
    }

    fn with(chain: Chain, sample_time_s: f32, params: &ParamSet) -> Result<Self, ParamError> {
        let tuning = Tuning::from_params(params);
        let mut core = Self {
            estimator: Mahony::new(tuning.est_kp, tuning.est_kp_ground, tuning.est_ki),
            commander: Commander::new(tuning, sample_time_s),
            chain,
            sample_time_s,
            ctrl_type: -1,
            pending: None,
            motor_test: None,
            telemetry: Telemetry::default(),
        };
        core.retune(params)?;
        core.apply_pending();
        Ok(core)
    }

    pub fn sample_time_s(&self) -> f32 {
        self.sample_time_s
    }

    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    pub fn armed(&self) -> bool {
        self.commander.armed()
    }

    /// Validate a parameter set and design what it selects; in force from
    /// the next step. A refused set changes nothing.
    pub fn retune(&mut self, ps: &ParamSet) -> Result<(), ParamError> {
        let ctrl_type = ps.i32(p::CTRL_TYPE);
        if self.armed() && self.ctrl_type >= 0 && ctrl_type != self.ctrl_type {
            return Err(ParamError::Locked("CTRL_TYPE changes only while disarmed"));
        }
        p::check_consistency(ps)?;
        self.chain.retune(ps)?;
        self.pending = Some((ctrl_type, Tuning::from_params(ps)));
        Ok(())
    }

    fn apply_pending(&mut self) {
        let Some((ctrl_type, tuning)) = self.pending.take() else { return };
        self.chain.apply_pending(ctrl_type == self.ctrl_type);
        self.ctrl_type = ctrl_type;
        self.estimator.set_gains(tuning.est_kp, tuning.est_kp_ground, tuning.est_ki);
        self.commander.set_tuning(tuning);
    }

    /// The oldest event not yet taken.
    pub fn take_event(&mut self) -> Option<CoreEvent> {
        self.commander.take_event()
    }

    /// Try to arm; on success the yaw setpoint holds the current heading and
    /// the controller starts from rest.
    pub fn arm(&mut self, now_us: u64) -> Result<(), ArmRefusal> {
        self.commander.arm(now_us, self.estimator.estimate().euler, self.estimator.aligned())?;
        self.chain.reset();
        Ok(())
    }

    /// The RC controller switch's position (0 low, 1 middle, 2 high), once read.
    pub fn controller_switch(&self) -> Option<u8> {
        self.commander.controller_switch()
    }

    /// MAV_CMD_DO_MOTOR_TEST's parameters: start (or, at zero throttle,
    /// stop) a test of one motor; see [`crate::commander::motor_test`].
    pub fn motor_test(&mut self, now_us: u64, p: [f32; 7]) -> Result<(), MotorTestRefusal> {
        self.motor_test = motor_test::request(now_us, self.armed(), 4, p)?;
        Ok(())
    }

    /// Disarm; without `force` only when the thrust setpoint is low.
    pub fn disarm(&mut self, force: bool) -> Result<(), DisarmRefusal> {
        self.commander.disarm(force)
    }

    pub fn gcs_heartbeat(&mut self, now_us: u64) {
        self.commander.gcs_heartbeat(now_us);
    }

    /// See [`Commander::offboard_setpoint`].
    pub fn offboard_setpoint(&mut self, now_us: u64, sp: OffboardSetpoint) -> bool {
        self.commander.offboard_setpoint(now_us, sp)
    }

    /// See [`Commander::manual_control`].
    pub fn manual_control(&mut self, now_us: u64, x: i16, y: i16, z: i16, r: i16) {
        self.commander.manual_control(now_us, x, y, z, r);
    }

    /// See [`Commander::rc_override`].
    pub fn rc_override(&mut self, frame: &RcFrame) -> bool {
        self.commander.rc_override(frame)
    }

    /// One control sample: estimator -> commander -> control chain -> outputs.
    pub fn step(&mut self, input: &StepInput) -> Outputs {
        self.apply_pending();
        let now = input.time_us;
        let dt = self.sample_time_s;
        // Sticks first: an arming gesture is judged on the attitude as
        // estimated before this sample, as a command between samples is.
        let attitude_before = self.estimator.estimate().euler;
        if self.commander.rc_input(now, input.rc, attitude_before, self.estimator.aligned()) {
            self.chain.reset();
        }
        let reading = match input.imu {
            Ok(r) if r.gyro_frd_rad_s.iter().chain(&r.accel_frd_m_s2).all(|v| v.is_finite()) => Some(r),
            _ => None,
        };
        if let Some(r) = reading {
            self.estimator.update(r.gyro_frd_rad_s, r.accel_frd_m_s2, dt, self.commander.armed());
        }
        self.commander.imu_read(reading.is_some());
        // The current follows the thrust the rotors made last sample.
        self.commander.battery_input(now, input.battery_pin_v, &self.telemetry.outputs.rotor_thrust_n);
        let setpoint = self.commander.supervise(now, &input.imu);
        let estimate = *self.estimator.estimate();
        let armed = self.commander.armed();
        let imu_ok = self.commander.imu_ok();
        let mut out = self.chain.run(&ChainInput {
            armed,
            imu_ok,
            setpoint: &setpoint,
            estimate: &estimate,
            thrust_hover: self.commander.tuning().thrust_hover,
            dt_s: dt,
        });
        if let Some(test) = self.motor_test {
            match test.drive(now, armed, out.outputs.esc_pulse_us) {
                Some(pulses) => out.outputs.esc_pulse_us = pulses,
                None => self.motor_test = None,
            }
        }
        self.telemetry = Telemetry {
            time_us: now,
            estimate,
            setpoint,
            control: out.control,
            outputs: out.outputs,
            armed,
            failsafe: self.commander.failsafe(),
            imu_healthy: imu_ok,
            aligned: self.estimator.aligned(),
            controller: self.ctrl_type,
            source: self.commander.source(),
            imu_faults: self.commander.imu_faults(),
            accel_frd_m_s2: reading.map_or(self.telemetry.accel_frd_m_s2, |r| r.accel_frd_m_s2),
            battery: *self.commander.battery(),
            scheduled_set: out.scheduled_set,
        };
        out.outputs
    }

    /// Start as a vehicle already in flight: the estimator aligned at
    /// `attitude` with `gyro_bias` (what the ground alignment would have
    /// found), armed, holding that attitude at `thrust`. For offline
    /// scenarios that begin in the air.
    pub fn start_in_flight(&mut self, now_us: u64, attitude: Euler<f32>, gyro_bias: [f32; 3], thrust: f32) {
        self.estimator.align_to(attitude, gyro_bias);
        self.commander.start_in_flight(now_us, attitude, thrust);
        self.chain.reset();
    }

    /// Replace the attitude setpoint (offline scenarios).
    pub fn set_setpoint(&mut self, now_us: u64, sp: AttitudeSetpoint) {
        self.commander.set_setpoint(now_us, sp);
    }

    /// Hover thrust setting (THR_HOVER).
    pub fn thrust_hover(&self) -> f32 {
        self.commander.tuning().thrust_hover
    }

    /// The attitude setpoint as a quaternion (ATTITUDE_TARGET).
    pub fn setpoint_quaternion(&self) -> Quat<f32> {
        let e = self.telemetry.setpoint.euler_rad;
        Quat::from_euler(Euler { roll_rad: e[0], pitch_rad: e[1], yaw_rad: e[2] })
    }
}

//! The commander: arming state, where setpoints come from, and failsafes,
//! as one type ([`Commander`]) over its checks and data:
//!
//! - [`arming`]: pre-arm checks that say which one failed, and the RC stick
//!   gesture;
//! - [`failsafe`]: RC loss, ground-station heartbeat loss and setpoint loss
//!   (level, descend, disarm), and the automatic disarms on the ground;
//! - [`rc`]: RC pulses to sticks;
//! - [`motor_test`]: one motor of the disarmed vehicle, for a bounded time;
//! - [`battery`]: the pack's voltage, current and charge, and its two levels.

pub mod arming;
pub mod battery;
pub mod failsafe;
pub mod motor_test;
pub mod rc;

use crate::control::AttitudeSetpoint;
use crate::hal::{ImuReading, RcFrame, SensorFault};
use crate::params::Tuning;
use crate::ring::Ring;
use arming::{ArmInputs, ArmRefusal, Gesture, StickGesture};
use battery::{Battery, BatteryState, Level};
use common::frame::{Euler, Quat, wrap_pi};
use failsafe::{AutoDisarm, Failsafe, FailsafeReason, age_s};
use rc::VALID_PULSE_US;

/// The battery is estimated every this many samples.
const BATTERY_EVERY: u32 = 10;

/// The kill switch is on above this fraction of the RC range (PX4's
/// RC_KILLSWITCH_TH).
pub const KILL_SWITCH_ON: f32 = 0.75;

/// Where the attitude setpoint comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Source {
    #[default]
    None,
    /// RC receiver or RC_CHANNELS_OVERRIDE.
    Rc,
    /// MANUAL_CONTROL from a ground station.
    Manual,
    /// SET_ATTITUDE_TARGET from a ground station or companion.
    Offboard,
}

impl Source {
    /// Whether the setpoints come over the ground link.
    pub fn from_ground_station(self) -> bool {
        matches!(self, Source::Manual | Source::Offboard)
    }
}

/// Consecutive failed IMU reads (10 ms each) before the IMU counts as failed.
pub const IMU_FAULT_SAMPLES: u32 = 10;

/// On the ground: the thrust setpoint below this fraction of hover (in the
/// air that much less thrust than weight is a fall, and the accelerometer
/// reads well under 1 g), the specific force within this band of 1 g, and
/// the body rates below this.
const LANDED_THRUST_PER_HOVER: f32 = 0.5;
const LANDED_ACCEL_BAND_M_S2: f32 = 2.0;
const LANDED_RATE_MAX_RAD_S: f32 = 0.5;
const G_M_S2: f32 = 9.80665;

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
    BatteryLow,
}

/// Why a disarm was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisarmRefusal {
    ThrustNotLow,
}

/// A setpoint from SET_ATTITUDE_TARGET; `None` fields are ignored (type_mask).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OffboardSetpoint {
    pub attitude: Option<Quat<f32>>,
    pub body_rate_rad_s: [Option<f32>; 3],
    pub thrust: Option<f32>,
}

/// The commander: whether the vehicle is armed, the setpoint it is asked to
/// hold and where it came from, the failsafes and automatic disarms, and
/// the events the operator is told of. It reads the estimate; it does not
/// touch the control chain (the core resets that when the vehicle arms).
#[derive(Clone, Debug)]
pub struct Commander {
    tuning: Tuning,
    sample_time_s: f32,
    setpoint: AttitudeSetpoint,
    source: Source,
    source_time_us: Option<u64>,
    last_rc_us: Option<u64>,
    last_gcs_heartbeat_us: Option<u64>,
    rc_gesture: StickGesture,
    /// The RC kill switch's last position read: on (upper) or not.
    kill_switch: bool,
    /// The RC controller switch's last position: 0 low, 1 middle, 2 high.
    controller_switch: Option<u8>,
    battery: Battery,
    battery_samples: u32,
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
    events: Ring<CoreEvent, 8>,
}

impl Commander {
    pub fn new(tuning: Tuning, sample_time_s: f32) -> Self {
        Self {
            tuning,
            sample_time_s,
            setpoint: AttitudeSetpoint::default(),
            source: Source::None,
            source_time_us: None,
            last_rc_us: None,
            last_gcs_heartbeat_us: None,
            rc_gesture: StickGesture::default(),
            kill_switch: false,
            controller_switch: None,
            battery: Battery::default(),
            battery_samples: 0,
            rc_override: None,
            armed: false,
            armed_us: 0,
            took_off: false,
            landed_since_us: None,
            failsafe: None,
            imu_fail_count: 0,
            imu_faults: 0,
            events: Ring::new(CoreEvent::Armed),
        }
    }

    pub fn set_tuning(&mut self, tuning: Tuning) {
        self.tuning = tuning;
    }

    pub fn tuning(&self) -> &Tuning {
        &self.tuning
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn source(&self) -> Source {
        self.source
    }

    pub fn failsafe(&self) -> Option<Failsafe> {
        self.failsafe
    }

    /// IMU failures so far (each ten failed reads in a row).
    pub fn imu_faults(&self) -> u32 {
        self.imu_faults
    }

    /// The IMU works: fewer than [`IMU_FAULT_SAMPLES`] failed reads in a row.
    pub fn imu_ok(&self) -> bool {
        self.imu_fail_count < IMU_FAULT_SAMPLES
    }

    fn push_event(&mut self, e: CoreEvent) {
        // Eight untaken events: the vehicle takes them every sample, so a
        // full ring means nobody listens, and the newest is the one dropped.
        let _ = self.events.push(e);
    }

    /// The oldest event not yet taken.
    pub fn take_event(&mut self) -> Option<CoreEvent> {
        self.events.pop()
    }

    fn link_up(&self, now_us: u64) -> bool {
        age_s(now_us, self.last_gcs_heartbeat_us) < self.tuning.fs_gcs_timeout_s
            || age_s(now_us, self.last_rc_us) < self.tuning.fs_rc_timeout_s
    }

    /// Try to arm with the vehicle at `attitude` (`aligned`: the estimate
    /// has settled); on success the yaw setpoint holds the current heading.
    pub fn arm(&mut self, now_us: u64, attitude: Euler<f32>, aligned: bool) -> Result<(), ArmRefusal> {
        if self.armed {
            return Err(ArmRefusal::AlreadyArmed);
        }
        let e = attitude;
        let tilt = libm::acosf((libm::cosf(e.roll_rad) * libm::cosf(e.pitch_rad)).clamp(-1.0, 1.0));
        let inputs = ArmInputs {
            imu_healthy: self.imu_fail_count == 0,
            aligned,
            tilt_rad: tilt,
            max_tilt_rad: self.tuning.arm_max_tilt_rad,
            thrust: self.setpoint.thrust,
            max_thrust: self.tuning.arm_thrust_max,
            link_up: self.link_up(now_us),
            failsafe: self.failsafe.is_some(),
            kill_switch: self.kill_switch,
            battery_critical: self.battery.state().level == Level::Critical,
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

    /// This sample's RC frame: the receiver's, else the newest override (at
    /// most one per sample). Returns whether its stick gesture armed the
    /// vehicle (the chain's state is then reset).
    pub fn rc_input(&mut self, now_us: u64, receiver: Option<RcFrame>, attitude: Euler<f32>, aligned: bool) -> bool {
        let override_frame = self.rc_override.take();
        let Some(frame) = receiver.or(override_frame) else { return false };
        let Some(sticks) = self.sticks(&frame) else { return false };
        self.last_rc_us = Some(now_us);
        self.read_switches(&frame);
        let max_gap_us = (self.tuning.fs_rc_timeout_s * 1e6) as u64;
        let mut armed = false;
        if let Some(g) = self.rc_gesture.update(sticks[2], sticks[3], now_us, max_gap_us) {
            match g {
                Gesture::Arm => armed = self.arm(now_us, attitude, aligned).is_ok(),
                Gesture::Disarm => {
                    let _ = self.disarm(false);
                }
            }
        }
        self.stick_setpoint(sticks[0], sticks[1], sticks[2], sticks[3]);
        self.take_source(Source::Rc, now_us);
        armed
    }

    /// The switches of an RC frame, each as a fraction of the RC range
    /// (a pulse outside the valid range leaves its last position): the
    /// kill switch disarms at once, in flight too, and holds arming off.
    fn read_switches(&mut self, frame: &RcFrame) {
        let t = self.tuning;
        let position = |ch: Option<usize>| {
            let pulse = frame.pulses_us[ch?] as f32;
            VALID_PULSE_US.contains(&pulse).then(|| t.rc.throttle(pulse))
        };
        if let Some(x) = position(t.kill_channel) {
            self.kill_switch = x > KILL_SWITCH_ON;
            if self.kill_switch && self.armed {
                self.auto_disarm(AutoDisarm::KillSwitch);
            }
        }
        if let Some(x) = position(t.controller_channel) {
            self.controller_switch = Some(if x < 1.0 / 3.0 {
                0
            } else if x < 2.0 / 3.0 {
                1
            } else {
                2
            });
        }
    }

    /// This sample's battery reading (`pin_v`: the ADC pin's voltage) and
    /// the rotor thrusts of the last sample; a worse level is an event (the
    /// critical one acts in [`Self::supervise`]).
    pub fn battery_input(&mut self, now_us: u64, pin_v: Option<f32>, rotor_thrust_n: &[f32; 4]) {
        // 10 Hz is plenty for a pack, and a board that measures none
        // (QEMU) spends nothing on it: the estimate costs a sample's
        // control law in soft floats.
        self.battery_samples = self.battery_samples.wrapping_add(1);
        if pin_v.is_none() || !self.battery_samples.is_multiple_of(BATTERY_EVERY) {
            return;
        }
        let (cfg, dt, armed) = (self.tuning.battery, self.sample_time_s * BATTERY_EVERY as f32, self.armed);
        if self.battery.update(&cfg, now_us, dt, pin_v, rotor_thrust_n, armed) == Some(Level::Low) {
            self.push_event(CoreEvent::BatteryLow);
        }
    }

    pub fn battery(&self) -> &BatteryState {
        self.battery.state()
    }

    /// The controller switch's position (0 low, 1 middle, 2 high), once read.
    pub fn controller_switch(&self) -> Option<u8> {
        self.controller_switch
    }

    /// This sample's IMU read: whether it gave a usable reading. Ten failed
    /// reads in a row count as an IMU failure (a failsafe).
    pub fn imu_read(&mut self, ok: bool) {
        if ok {
            self.imu_fail_count = 0;
            return;
        }
        self.imu_fail_count = self.imu_fail_count.saturating_add(1);
        if self.imu_fail_count == IMU_FAULT_SAMPLES {
            self.imu_faults += 1;
            self.push_event(CoreEvent::ImuFault);
        }
    }

    /// After the estimate: the ground checks, the failsafes, and the
    /// setpoint in force this sample.
    pub fn supervise(&mut self, now_us: u64, imu: &Result<ImuReading, SensorFault>) -> AttitudeSetpoint {
        self.update_ground(now_us, imu);
        self.update_failsafe(now_us);
        self.effective_setpoint()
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
        let lost = if self.imu_ok() { lost } else { Some(FailsafeReason::ImuFault) };
        // A critical battery does not come back: it stays the reason.
        let lost =
            if self.battery.state().level == Level::Critical { Some(FailsafeReason::BatteryCritical) } else { lost };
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

    /// Armed in flight, holding `attitude` at `thrust` on ground-station
    /// setpoints (offline scenarios that begin in the air).
    pub fn start_in_flight(&mut self, now_us: u64, attitude: Euler<f32>, thrust: f32) {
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
    }

    /// Replace the attitude setpoint (offline scenarios).
    pub fn set_setpoint(&mut self, now_us: u64, sp: AttitudeSetpoint) {
        self.setpoint = sp;
        self.take_source(Source::Offboard, now_us);
        self.last_gcs_heartbeat_us = Some(now_us);
    }
}

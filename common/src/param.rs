//! The one parameter table of the flight controller.
//!
//! Every gain and limit is declared here once: name (at most 16 characters,
//! the MAVLink limit), stable index (its position; append only), type,
//! default, range, unit, group and doc. The flight controller serves these
//! over the MAVLink parameter protocol; the ground station joins the same
//! metadata to live values.
//!
//! ```
//! use common::param::{self, PARAMS};
//! assert_eq!(PARAMS[param::PP_OMEGA_N.0].name, "PP_OMEGA_N");
//! assert_eq!(param::find("pp_omega_n"), Some(param::PP_OMEGA_N));
//! ```

/// The stored type of a parameter (MAVLink MAV_PARAM_TYPE REAL32 or INT32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamType {
    Real32,
    Int32,
}

impl ParamType {
    pub const fn name(self) -> &'static str {
        match self {
            ParamType::Real32 => "REAL32",
            ParamType::Int32 => "INT32",
        }
    }
}

/// Index of a parameter in [`PARAMS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ParamId(pub usize);

/// Declaration of one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamMeta {
    pub name: &'static str,
    pub ty: ParamType,
    pub default: f32,
    pub min: f32,
    pub max: f32,
    pub unit: &'static str,
    pub group: &'static str,
    /// The description, on the host only: the firmware serves it from the
    /// compressed metadata file ([`crate::metadata`]) instead of flash.
    #[cfg(feature = "std")]
    pub doc: &'static str,
}

/// A parameter value as stored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamValue {
    Real(f32),
    Int(i32),
}

impl ParamValue {
    pub fn as_f32(self) -> f32 {
        match self {
            ParamValue::Real(v) => v,
            ParamValue::Int(i) => i as f32,
        }
    }
}

/// Why a value was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    UnknownName,
    NotFinite,
    OutOfRange {
        min: f32,
        max: f32,
    },
    NotAnInteger,
    WrongType,
    /// The parameter cannot change in the current state (why).
    Locked(&'static str),
    /// The value is in range but the design it feeds has no solution.
    DesignFailed,
    /// A law whose closed loop on the model is not stable with the margin:
    /// the slowest pole's magnitude per sample, the largest allowed, and the
    /// state (raw gains) or axis it moves most.
    Unstable {
        magnitude: f32,
        limit: f32,
        state: &'static str,
    },
    /// The value is in range but contradicts another parameter (which).
    Inconsistent(&'static str),
}

/// Why a vehicle refused a parameter, as MAVLink's PARAM_ERROR carries it
/// (MAV_PARAM_ERROR's values): written by the flight controller beside its
/// STATUSTEXT, read by the ground station, so a refusal is known by its
/// kind and never by parsing prose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Refusal {
    DoesNotExist = 1,
    ValueOutOfRange = 2,
    PermissionDenied = 3,
    TypeMismatch = 7,
}

impl Refusal {
    pub const ALL: [Self; 4] = [Self::DoesNotExist, Self::ValueOutOfRange, Self::PermissionDenied, Self::TypeMismatch];

    pub const fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.code() == code)
    }

    /// The name the API gives it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::DoesNotExist => "does-not-exist",
            Self::ValueOutOfRange => "value-out-of-range",
            Self::PermissionDenied => "permission-denied",
            Self::TypeMismatch => "type-mismatch",
        }
    }
}

impl ParamError {
    /// The refusal a vehicle reports for this error.
    pub const fn refusal(&self) -> Refusal {
        match self {
            ParamError::UnknownName => Refusal::DoesNotExist,
            ParamError::WrongType => Refusal::TypeMismatch,
            ParamError::Locked(_) => Refusal::PermissionDenied,
            ParamError::NotFinite
            | ParamError::OutOfRange { .. }
            | ParamError::NotAnInteger
            | ParamError::DesignFailed
            | ParamError::Unstable { .. }
            | ParamError::Inconsistent(_) => Refusal::ValueOutOfRange,
        }
    }
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ParamError::UnknownName => write!(f, "unknown parameter"),
            ParamError::NotFinite => write!(f, "value is not finite"),
            ParamError::OutOfRange { min, max } => write!(f, "value out of range [{min}, {max}]"),
            ParamError::NotAnInteger => write!(f, "value must be an integer"),
            ParamError::WrongType => write!(f, "wrong parameter type"),
            ParamError::Locked(why) => write!(f, "{why}"),
            ParamError::DesignFailed => write!(f, "no controller design for this value"),
            ParamError::Unstable { magnitude, limit, state } => {
                write!(f, "unstable: pole |z| {magnitude:.3} > {limit} ({state})")
            }
            ParamError::Inconsistent(why) => write!(f, "{why}"),
        }
    }
}

impl ParamMeta {
    /// Check a candidate value against type and range.
    pub fn check(&self, value: f32) -> Result<ParamValue, ParamError> {
        if !value.is_finite() {
            return Err(ParamError::NotFinite);
        }
        if value < self.min || value > self.max {
            return Err(ParamError::OutOfRange { min: self.min, max: self.max });
        }
        match self.ty {
            ParamType::Real32 => Ok(ParamValue::Real(value)),
            ParamType::Int32 => {
                if libm::roundf(value) != value {
                    return Err(ParamError::NotAnInteger);
                }
                Ok(ParamValue::Int(value as i32))
            }
        }
    }

    pub fn default_value(&self) -> ParamValue {
        match self.ty {
            ParamType::Real32 => ParamValue::Real(self.default),
            ParamType::Int32 => ParamValue::Int(self.default as i32),
        }
    }
}

macro_rules! params {
    ($( $id:ident : $ty:ident = $def:expr, [$min:expr, $max:expr], $unit:literal, $group:literal, $doc:literal; )*) => {
        params!(@ids 0usize, $($id,)*);
        /// Every parameter; the position is the MAVLink param_index.
        pub const PARAMS: &[ParamMeta] = &[
            $( ParamMeta { name: stringify!($id), ty: ParamType::$ty, default: $def, min: $min, max: $max, unit: $unit, group: $group, #[cfg(feature = "std")] doc: $doc }, )*
        ];
    };
    (@ids $n:expr, $id:ident, $($rest:ident,)*) => {
        pub const $id: ParamId = ParamId($n);
        params!(@ids $n + 1usize, $($rest,)*);
    };
    (@ids $n:expr,) => {};
}

/// Controller selection values of [`CTRL_TYPE`].
pub mod controller {
    pub const POLE_PLACEMENT: i32 = 0;
    pub const LQR: i32 = 1;
    pub const TVLQR: i32 = 2;
    pub const PID: i32 = 3;
    /// Document 001's gain-scheduled LQR: the thrust-vectoring quad only.
    pub const SCHEDULED: i32 = 4;
    /// The robust LQR: designed on each axis with its motors' lag, with an
    /// optional prescribed degree of stability (LQR_DECAY): the thesis's
    /// future work.
    pub const ROBUST_LQR: i32 = 5;
    /// State feedback with the gains given as parameters (RAW_K*), checked.
    pub const RAW: i32 = 6;
    /// Indexed by CTRL_TYPE.
    pub const NAMES: [&str; 7] = ["pole-placement", "lqr", "tvlqr", "pid", "scheduled-lqr", "robust-lqr", "raw-gains"];
    /// The laws of the fixed-rotor "+" quad.
    pub const FIXED_ROTOR: [&str; 5] = ["pole-placement", "lqr", "tvlqr", "pid", "robust-lqr"];

    /// The CTRL_TYPE of a law's name.
    pub fn index(name: &str) -> Option<i32> {
        NAMES.iter().position(|n| *n == name).map(|i| i as i32)
    }
}

// Bryson defaults of document 000: 1/3.14^2, 1/13.96^2, 1/20^2.
params! {
    CTRL_TYPE: Int32 = 0.0, [0.0, 6.0], "", "control", "Attitude controller: 0 pole placement (thesis), 1 steady-state LQR, 2 time-varying LQR, 3 cascaded PID, 5 robust LQR, designed with the motor lag (the + quad); 4 gain-scheduled LQR (the thrust-vectoring quad); 6 the gains RAW_K* as given, checked for stability on the model. Changes only while disarmed.";
    CTRL_INT_EN: Int32 = 0.0, [0.0, 1.0], "", "control", "Integral action on the state-feedback laws (0 reproduces the document's laws exactly).";
    CTRL_INT_RATE: Real32 = 1.0, [0.0, 5.0], "1/s", "control", "Integral rate of the state-feedback laws: the angle gain times this acts on the integrated angle error.";
    CTRL_INT_MAX: Real32 = 1.0, [0.0, 10.0], "N", "control", "Largest control input the integral term may contribute (U_yaw in N m).";
    PP_OMEGA_N: Real32 = 10.0, [1.0, 40.0], "rad/s", "pole placement", "Natural frequency of the placed closed-loop poles (thesis: 10).";
    PP_ZETA: Real32 = 0.8, [0.1, 2.0], "", "pole placement", "Damping ratio of the placed closed-loop poles (thesis: 0.8).";
    LQR_Q_ANG: Real32 = 0.101_424_2, [1e-6, 1e4], "1/rad^2", "lqr", "LQR weight on angle error (Bryson, thesis: 1/3.14^2).";
    LQR_Q_RATE: Real32 = 0.005_131_3, [1e-8, 1e4], "s^2/rad^2", "lqr", "LQR weight on rate error (Bryson, thesis: 1/13.96^2).";
    LQR_R: Real32 = 0.0025, [1e-6, 1e4], "1/N^2", "lqr", "LQR weight on each control input (Bryson, thesis: 1/20^2).";
    ATT_ROLL_P: Real32 = 6.5, [0.0, 20.0], "1/s", "pid", "Roll angle gain: rate setpoint per angle error.";
    ATT_PITCH_P: Real32 = 6.5, [0.0, 20.0], "1/s", "pid", "Pitch angle gain: rate setpoint per angle error.";
    ATT_YAW_P: Real32 = 2.8, [0.0, 20.0], "1/s", "pid", "Yaw angle gain: rate setpoint per angle error.";
    RATE_ROLL_P: Real32 = 25.0, [0.0, 200.0], "1/s", "pid", "Roll rate proportional gain (angular acceleration per rate error).";
    RATE_ROLL_I: Real32 = 20.0, [0.0, 500.0], "1/s^2", "pid", "Roll rate integral gain.";
    RATE_ROLL_D: Real32 = 0.3, [0.0, 10.0], "", "pid", "Roll rate derivative gain.";
    RATE_PITCH_P: Real32 = 25.0, [0.0, 200.0], "1/s", "pid", "Pitch rate proportional gain.";
    RATE_PITCH_I: Real32 = 20.0, [0.0, 500.0], "1/s^2", "pid", "Pitch rate integral gain.";
    RATE_PITCH_D: Real32 = 0.3, [0.0, 10.0], "", "pid", "Pitch rate derivative gain.";
    RATE_YAW_P: Real32 = 15.0, [0.0, 200.0], "1/s", "pid", "Yaw rate proportional gain.";
    RATE_YAW_I: Real32 = 5.0, [0.0, 500.0], "1/s^2", "pid", "Yaw rate integral gain.";
    RATE_YAW_D: Real32 = 0.0, [0.0, 10.0], "", "pid", "Yaw rate derivative gain.";
    RATE_I_MAX: Real32 = 30.0, [0.0, 500.0], "rad/s^2", "pid", "Limit of each rate integrator.";
    ATT_ANG_MAX: Real32 = 35.0, [5.0, 80.0], "deg", "limits", "Largest roll and pitch setpoint.";
    ATT_RATE_MAX: Real32 = 220.0, [10.0, 1000.0], "deg/s", "limits", "Largest roll and pitch rate setpoint.";
    ATT_YRATE_MAX: Real32 = 200.0, [10.0, 1000.0], "deg/s", "limits", "Largest yaw rate setpoint.";
    EST_KP: Real32 = 0.05, [0.0, 20.0], "1/s", "estimator", "Attitude estimator: accelerometer correction gain in flight (low: in flight the accelerometer also measures manoeuvres).";
    EST_KI: Real32 = 0.05, [0.0, 5.0], "1/s^2", "estimator", "Attitude estimator: gyro bias estimation gain (on the ground only).";
    ARM_MAX_TILT: Real32 = 10.0, [1.0, 90.0], "deg", "commander", "Arming refused above this tilt.";
    ARM_THR_MAX: Real32 = 0.1, [0.0, 1.0], "", "commander", "Arming refused above this normalised thrust setpoint.";
    FS_RC_TIMEOUT: Real32 = 0.5, [0.1, 10.0], "s", "failsafe", "RC input loss failsafe delay.";
    FS_GCS_TIMEOUT: Real32 = 5.0, [0.5, 60.0], "s", "failsafe", "Ground-station heartbeat loss failsafe delay.";
    FS_GCS_ENABLE: Int32 = 1.0, [0.0, 1.0], "", "failsafe", "Ground-station loss failsafe while flying on ground-station setpoints.";
    FS_DESC_THR: Real32 = 0.85, [0.0, 1.0], "", "failsafe", "Failsafe descent thrust as a fraction of hover thrust.";
    FS_DESC_TIME: Real32 = 10.0, [0.0, 120.0], "s", "failsafe", "Failsafe descent time before disarming.";
    RC_MAP_ROLL: Int32 = 1.0, [1.0, 6.0], "", "rc", "RC channel of roll.";
    RC_MAP_PITCH: Int32 = 2.0, [1.0, 6.0], "", "rc", "RC channel of pitch.";
    RC_MAP_THR: Int32 = 3.0, [1.0, 6.0], "", "rc", "RC channel of throttle.";
    RC_MAP_YAW: Int32 = 4.0, [1.0, 6.0], "", "rc", "RC channel of yaw rate.";
    RC_MIN_US: Real32 = 1000.0, [800.0, 1500.0], "us", "rc", "RC pulse at stick minimum.";
    RC_MAX_US: Real32 = 2000.0, [1500.0, 2200.0], "us", "rc", "RC pulse at stick maximum.";
    RC_DZ_US: Real32 = 10.0, [0.0, 100.0], "us", "rc", "RC deadband around centre (roll, pitch, yaw).";
    THR_HOVER: Real32 = 0.2749, [0.05, 0.9], "", "mixer", "Normalised thrust that holds the vehicle (used by failsafe descent and offline flights; quad-tilt flies its gain table's rotor speeds at this thrust).";
    LQR_R_YAW: Real32 = 1.04, [1e-6, 1e4], "1/(N m)^2", "lqr", "LQR weight on the yaw input (Bryson on the yaw authority, 1/0.98^2; the thesis's 0.0025 makes the yaw loop faster than the motors and it limit-cycles).";
    EST_KP_GND: Real32 = 2.0, [0.0, 20.0], "1/s", "estimator", "Attitude estimator: accelerometer correction gain while disarmed (at rest it measures gravity only).";
    SCHED_MARGIN: Real32 = 0.05, [0.0, 1.0], "", "scheduled lqr", "Gain scheduling: how much lower (eq 30's index) a gain set must be than the active one to take over (0: the document's rule).";
    SCHED_DWELL: Int32 = 10.0, [1.0, 100.0], "samples", "scheduled lqr", "Gain scheduling: samples a better set must stay better before it takes over (1: the document's rule).";
    SCHED_RHO2: Real32 = 0.5, [0.0, 10.0], "", "scheduled lqr", "Gain scheduling: weight of the reference's distance in eq 30's index (document: 0.5).";
    COM_OF_LOSS_T: Real32 = 1.0, [0.1, 60.0], "s", "failsafe", "Offboard setpoint loss failsafe delay: SET_ATTITUDE_TARGET and MANUAL_CONTROL time out after this even while heartbeats continue (PX4's COM_OF_LOSS_T).";
    COM_DISARM_PRFLT: Real32 = 10.0, [1.0, 60.0], "s", "commander", "Disarm when armed on the ground this long without taking off (PX4's COM_DISARM_PRFLT, ArduPilot's DISARM_DELAY).";
    COM_DISARM_LAND: Real32 = 2.0, [0.1, 20.0], "s", "commander", "Disarm when landed this long after a flight: thrust setpoint low and the IMU at rest under gravity (PX4's COM_DISARM_LAND).";
    TVLQR_INIT: Int32 = 0.0, [0.0, 1.0], "", "lqr", "Where the time-varying LQR's Riccati recursion starts at each arming: 0 the steady-state (DARE) solution at hover; 1 the thesis's forward recursion from P0 = 0.1 I (the gain grows from small towards the DLQR's). Changes only while disarmed.";
    LQR_DECAY: Real32 = 0.0, [0.0, 10.0], "rad/s", "lqr", "Robust LQR (CTRL_TYPE 5), designed with the motor lag in its model: every closed-loop pole of the design decays at least as fast as exp(-LQR_DECAY t). 0 leaves the poles where the weights put them; a faster decay makes the loop faster and leaves less margin.";
    MDL_IXX: Real32 = 0.0174775, [1e-4, 1.0], "kg m^2", "model", "Roll inertia the laws are designed on (thesis: 0.0174775; fc-sitl identify estimates it).";
    MDL_IYY: Real32 = 0.0181872, [1e-4, 1.0], "kg m^2", "model", "Pitch inertia the laws are designed on (thesis: 0.0181872).";
    MDL_IZZ: Real32 = 0.0344789, [1e-4, 1.0], "kg m^2", "model", "Yaw inertia the laws are designed on (thesis: 0.0344789).";
    MDL_ARM: Real32 = 0.29, [0.05, 2.0], "m", "model", "Arm length: roll and pitch torque per unit input (thesis: 0.29).";
    MDL_KT: Real32 = 2.0e-5, [1e-7, 1e-3], "N/(rad/s)^2", "model", "Rotor thrust coefficient b (assumed 2.0e-5): rotor speed from thrust, for the rotor momentum.";
    MDL_KD: Real32 = 3.8e-7, [1e-10, 1e-4], "N m/(rad/s)^2", "model", "Rotor drag coefficient d (assumed 3.8e-7): the yaw torque per thrust, d/b, in the mixer.";
    MDL_JR: Real32 = 1.0e-4, [0.0, 1e-2], "kg m^2", "model", "Rotor inertia (assumed 1.0e-4): the time-varying LQR's gyroscopic terms, and the yaw torque of a rotor's spin-up that every law's yaw loop is checked against.";
    MDL_TAU_M: Real32 = 0.03, [0.001, 0.5], "s", "model", "Motor time constant (assumed 0.03): the robust LQR's motor model.";
    RC_MAP_KILL: Int32 = 0.0, [0.0, 6.0], "", "rc", "RC channel of the kill switch (0: none). Upper position, above 75 % of the RC range: the vehicle disarms at once, in flight too, and arming is refused while it stays there.";
    RC_MAP_CTRL: Int32 = 0.0, [0.0, 6.0], "", "rc", "RC channel of the controller switch (0: none). Low third: pole placement; middle: LQR; high: robust LQR. Takes effect only while disarmed.";
    BAT_N_CELLS: Int32 = 4.0, [1.0, 12.0], "", "battery", "Cells in series (the thesis's quad: 4S).";
    BAT_LOW_V: Real32 = 14.0, [0.0, 60.0], "V", "battery", "Pack voltage (filtered, 2 s) below which the vehicle warns (0: never).";
    BAT_CRIT_V: Real32 = 13.2, [0.0, 60.0], "V", "battery", "Pack voltage (filtered, 2 s) below which the failsafe levels, descends and disarms, and arming is refused (0: never).";
    BAT_V_DIV: Real32 = 6.1, [1.0, 30.0], "", "battery", "Pack voltage per ADC pin voltage: the divider's (R1 + R2) / R2 (51k over 10k: 6.1).";
    BAT_R_INT: Real32 = 0.06, [0.0, 1.0], "ohm", "battery", "Pack resistance, for the charge left under load.";
    BAT_I_K: Real32 = 0.35, [0.0, 10.0], "A/N^1.5", "battery", "Current per rotor thrust to the 3/2 (no current sensor): 0.35 for 11 inch rotors on 4S, about 9 A in hover.";
    RAW_K11: Real32 = 5.565, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per roll angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K12: Real32 = 0.9189, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per roll rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K13: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per pitch angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K14: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per pitch rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K15: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per yaw angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K16: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_roll per yaw rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K21: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per roll angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K22: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per roll rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K23: Real32 = 5.791, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per pitch angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K24: Real32 = 0.9562, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per pitch rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K25: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per yaw angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K26: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_pitch per yaw rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K31: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per roll angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K32: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per roll rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K33: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per pitch angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K34: Real32 = 0.0, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per pitch rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K35: Real32 = 3.184, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per yaw angle error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    RAW_K36: Real32 = 0.5257, [-1000.0, 1000.0], "", "raw gains", "Raw gain: U_yaw per yaw rate error (CTRL_TYPE 6; u = -K x over the thesis's state).";
    MDL_MASS: Real32 = 1.44123, [0.05, 50.0], "kg", "model", "Mass (thesis: 1.44123): the rotors' speed in hover, which sets how hard their spin-up kicks the yaw axis (MDL_JR).";
}

/// Whether a parameter is locked while armed: what decides how the vehicle
/// reacts to a fault or to the sticks (RC mapping and calibration, failsafe
/// enables and timeouts, arming limits), the controller type and where the
/// TV-LQR starts. Gains and
/// setpoint limits stay tunable in flight.
pub fn locked_while_armed(id: ParamId) -> bool {
    id == CTRL_TYPE || id == TVLQR_INIT || matches!(PARAMS[id.0].group, "rc" | "failsafe" | "commander" | "battery")
}

/// The largest pole magnitude per sample raw gains may give the closed loop
/// on the model: its slowest mode decays within 2 s (e^(-0.01 / 2)).
pub const RAW_POLE_MAX: f32 = 0.995;

/// The largest pole magnitude per sample a designed law may give its loop
/// on the model as flown (`fc::control::loop_check`): 1, the loop grows.
/// A designed law's slow modes (the PID's integrator, near 1) are its
/// designer's choice; its instability is not. The radius is read as
/// `|M^1024|^(1/1024)`, so "grows" means larger after 10 s than at the start.
pub const LOOP_POLE_MAX: f32 = 1.0;

/// The range of MDL_KD / MDL_KT, the rotors' drag torque per thrust [m].
pub const YAW_PER_THRUST_M: (f32, f32) = (0.001, 0.5);

/// Usable RC stick travel each side of centre beyond the dead band [us].
pub const RC_MIN_TRAVEL_US: f32 = 100.0;

/// Checks across parameters that a range per parameter cannot express.
pub fn check_consistency(ps: &ParamSet) -> Result<(), ParamError> {
    // The switches (0: none) on channels of their own too.
    let map = [
        ps.i32(RC_MAP_ROLL),
        ps.i32(RC_MAP_PITCH),
        ps.i32(RC_MAP_THR),
        ps.i32(RC_MAP_YAW),
        ps.i32(RC_MAP_KILL),
        ps.i32(RC_MAP_CTRL),
    ];
    for i in 0..map.len() {
        if map[i] != 0 && map[i + 1..].contains(&map[i]) {
            return Err(ParamError::Inconsistent("two RC functions on one channel"));
        }
    }
    let half_travel = 0.5 * (ps.f32(RC_MAX_US) - ps.f32(RC_MIN_US)) - ps.f32(RC_DZ_US);
    if !(half_travel >= RC_MIN_TRAVEL_US) {
        return Err(ParamError::Inconsistent("RC (MAX-MIN)/2 - DZ must be >= 100 us"));
    }
    // The warning before the failsafe.
    let (low, crit) = (ps.f32(BAT_LOW_V), ps.f32(BAT_CRIT_V));
    if low > 0.0 && crit > 0.0 && !(crit < low) {
        return Err(ParamError::Inconsistent("BAT_CRIT_V must be below BAT_LOW_V"));
    }
    // A propeller's drag per thrust, d/b: centimetres (the thesis's 0.019 m).
    let yaw_per_thrust = ps.f32(MDL_KD) / ps.f32(MDL_KT);
    if !(YAW_PER_THRUST_M.0..=YAW_PER_THRUST_M.1).contains(&yaw_per_thrust) {
        return Err(ParamError::Inconsistent("MDL_KD / MDL_KT (d/b) must be within 0.001..0.5 m"));
    }
    // A rigid body's principal moments: each at most the sum of the others.
    let [x, y, z] = [ps.f32(MDL_IXX), ps.f32(MDL_IYY), ps.f32(MDL_IZZ)];
    if x > y + z || y > x + z || z > x + y {
        return Err(ParamError::Inconsistent("MDL_IXX, MDL_IYY, MDL_IZZ: each at most the sum of the other two"));
    }
    Ok(())
}

/// One line of a QGroundControl `.params` file. The value is written in
/// the shortest form that reads back to the same `f32` (a fixed count of
/// decimals would turn a tiny value into 0).
#[cfg(feature = "std")]
pub fn params_file_line(sys: u8, comp: u8, name: &str, value: f32, param_type: u32) -> std::string::String {
    std::format!("{sys}\t{comp}\t{name}\t{value}\t{param_type}\n")
}

/// Case-insensitive lookup by name (MAVProxy upper-cases names).
pub fn find(name: &str) -> Option<ParamId> {
    PARAMS.iter().position(|p| p.name.eq_ignore_ascii_case(name)).map(ParamId)
}

/// Look up a MAVLink param_id field: up to 16 bytes, NUL-padded.
pub fn find_bytes(name: &[u8]) -> Option<ParamId> {
    let end = name.iter().position(|&b| b == 0).unwrap_or(name.len());
    core::str::from_utf8(&name[..end]).ok().and_then(find)
}

/// The parameter values of a vehicle, indexed by [`ParamId`].
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSet {
    values: [ParamValue; PARAMS.len()],
}

impl Default for ParamSet {
    fn default() -> Self {
        let mut values = [ParamValue::Real(0.0); PARAMS.len()];
        for (v, meta) in values.iter_mut().zip(PARAMS) {
            *v = meta.default_value();
        }
        Self { values }
    }
}

impl ParamSet {
    /// The defaults with the model (MDL_*) of `af`: what a vehicle built
    /// for that airframe starts with.
    pub fn for_airframe(af: &crate::airframe::Airframe) -> Result<Self, ParamError> {
        let mut ps = Self::default();
        ps.set_model(af)?;
        Ok(ps)
    }

    /// The model parameters (MDL_*) from `af`, each checked as a PARAM_SET.
    pub fn set_model(&mut self, af: &crate::airframe::Airframe) -> Result<(), ParamError> {
        let [ixx, iyy, izz] = af.inertia_kg_m2;
        for (id, v) in [
            (MDL_IXX, ixx),
            (MDL_IYY, iyy),
            (MDL_IZZ, izz),
            (MDL_ARM, af.arm_length_m),
            (MDL_KT, af.thrust_coeff_n_s2_rad2),
            (MDL_KD, af.drag_coeff_n_m_s2_rad2),
            (MDL_JR, af.rotor_inertia_kg_m2),
            (MDL_TAU_M, af.motor_time_constant_s),
            (MDL_MASS, af.mass_kg),
        ] {
            self.set(id, v as f32)?;
        }
        Ok(())
    }

    pub fn get(&self, id: ParamId) -> ParamValue {
        self.values[id.0]
    }

    pub fn f32(&self, id: ParamId) -> f32 {
        self.values[id.0].as_f32()
    }

    pub fn i32(&self, id: ParamId) -> i32 {
        match self.values[id.0] {
            ParamValue::Int(i) => i,
            ParamValue::Real(v) => v as i32,
        }
    }

    /// Set after checking type and range; the old value stays on error.
    pub fn set(&mut self, id: ParamId, value: f32) -> Result<ParamValue, ParamError> {
        let meta = PARAMS.get(id.0).ok_or(ParamError::UnknownName)?;
        let v = meta.check(value)?;
        self.values[id.0] = v;
        Ok(v)
    }

    /// Serialise for storage: `VTP1`, count, then (name[16], value bits) per
    /// parameter, then a CRC-32. Stored by name so that a table that grows
    /// still reads old files.
    pub fn encode(&self, out: &mut [u8]) -> Option<usize> {
        let need = Self::encoded_len();
        if out.len() < need {
            return None;
        }
        out[..4].copy_from_slice(b"VTP1");
        out[4..8].copy_from_slice(&(PARAMS.len() as u32).to_le_bytes());
        let mut at = 8;
        for (meta, v) in PARAMS.iter().zip(&self.values) {
            let mut name = [0u8; 16];
            name[..meta.name.len()].copy_from_slice(meta.name.as_bytes());
            out[at..at + 16].copy_from_slice(&name);
            let bits = match v {
                ParamValue::Real(f) => f.to_bits(),
                ParamValue::Int(i) => *i as u32,
            };
            out[at + 16..at + 20].copy_from_slice(&bits.to_le_bytes());
            at += 20;
        }
        let crc = crc32(&out[..at]);
        out[at..at + 4].copy_from_slice(&crc.to_le_bytes());
        Some(at + 4)
    }

    pub const fn encoded_len() -> usize {
        8 + 20 * PARAMS.len() + 4
    }

    /// The length of the valid parameter image at the start of `data` (what
    /// follows it is another record's, e.g. the signing key's).
    pub fn image_len(data: &[u8]) -> Option<usize> {
        if data.len() < 12 || &data[..4] != b"VTP1" {
            return None;
        }
        let n = u32::from_le_bytes(data[4..8].try_into().ok()?) as usize;
        let end = n.checked_mul(20)?.checked_add(8)?;
        let crc = data.get(end..end.checked_add(4)?)?;
        (crc32(&data[..end]).to_le_bytes() == crc).then_some(end + 4)
    }

    /// Read stored values; entries with unknown names or invalid values are
    /// skipped (their defaults stay). Returns how many were applied, or
    /// `None` if the data is not a valid parameter image.
    pub fn decode(&mut self, data: &[u8]) -> Option<usize> {
        if data.len() < 12 || &data[..4] != b"VTP1" {
            return None;
        }
        let n = u32::from_le_bytes(data[4..8].try_into().ok()?) as usize;
        let end = 8 + 20 * n;
        if data.len() < end + 4 || crc32(&data[..end]) != u32::from_le_bytes(data[end..end + 4].try_into().ok()?) {
            return None;
        }
        let mut applied = 0;
        for k in 0..n {
            let rec = &data[8 + 20 * k..8 + 20 * (k + 1)];
            let Some(id) = find_bytes(&rec[..16]) else { continue };
            let bits = u32::from_le_bytes(rec[16..20].try_into().ok()?);
            let value = match PARAMS[id.0].ty {
                ParamType::Real32 => f32::from_bits(bits),
                ParamType::Int32 => bits as i32 as f32,
            };
            if self.set(id, value).is_ok() {
                applied += 1;
            }
        }
        Some(applied)
    }
}

/// CRC-32 (IEEE 802.3), bitwise: small code for the firmware.
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = Crc32::new();
    crc.update(data);
    crc.finish()
}

/// [`crc32`] over data that comes in pieces (e.g. read page by page).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc32(u32);

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc32 {
    pub const fn new() -> Self {
        Self(0xFFFF_FFFF)
    }

    pub fn update(&mut self, data: &[u8]) {
        let mut crc = self.0;
        for &b in data {
            crc ^= b as u32;
            for _ in 0..8 {
                let mask = (crc & 1).wrapping_neg();
                crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
            }
        }
        self.0 = crc;
    }

    pub fn finish(self) -> u32 {
        !self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The MAVLink param_index of each name is part of the protocol: a ground
    /// station may cache it. Append new parameters; never reorder.
    const FROZEN: &[&str] = &[
        "CTRL_TYPE",
        "CTRL_INT_EN",
        "CTRL_INT_RATE",
        "CTRL_INT_MAX",
        "PP_OMEGA_N",
        "PP_ZETA",
        "LQR_Q_ANG",
        "LQR_Q_RATE",
        "LQR_R",
        "ATT_ROLL_P",
        "ATT_PITCH_P",
        "ATT_YAW_P",
        "RATE_ROLL_P",
        "RATE_ROLL_I",
        "RATE_ROLL_D",
        "RATE_PITCH_P",
        "RATE_PITCH_I",
        "RATE_PITCH_D",
        "RATE_YAW_P",
        "RATE_YAW_I",
        "RATE_YAW_D",
        "RATE_I_MAX",
        "ATT_ANG_MAX",
        "ATT_RATE_MAX",
        "ATT_YRATE_MAX",
        "EST_KP",
        "EST_KI",
        "ARM_MAX_TILT",
        "ARM_THR_MAX",
        "FS_RC_TIMEOUT",
        "FS_GCS_TIMEOUT",
        "FS_GCS_ENABLE",
        "FS_DESC_THR",
        "FS_DESC_TIME",
        "RC_MAP_ROLL",
        "RC_MAP_PITCH",
        "RC_MAP_THR",
        "RC_MAP_YAW",
        "RC_MIN_US",
        "RC_MAX_US",
        "RC_DZ_US",
        "THR_HOVER",
        "LQR_R_YAW",
        "EST_KP_GND",
        "SCHED_MARGIN",
        "SCHED_DWELL",
        "SCHED_RHO2",
        "COM_OF_LOSS_T",
        "COM_DISARM_PRFLT",
        "COM_DISARM_LAND",
        "TVLQR_INIT",
        "LQR_DECAY",
        "MDL_IXX",
        "MDL_IYY",
        "MDL_IZZ",
        "MDL_ARM",
        "MDL_KT",
        "MDL_KD",
        "MDL_JR",
        "MDL_TAU_M",
        "RC_MAP_KILL",
        "RC_MAP_CTRL",
        "BAT_N_CELLS",
        "BAT_LOW_V",
        "BAT_CRIT_V",
        "BAT_V_DIV",
        "BAT_R_INT",
        "BAT_I_K",
        "RAW_K11",
        "RAW_K12",
        "RAW_K13",
        "RAW_K14",
        "RAW_K15",
        "RAW_K16",
        "RAW_K21",
        "RAW_K22",
        "RAW_K23",
        "RAW_K24",
        "RAW_K25",
        "RAW_K26",
        "RAW_K31",
        "RAW_K32",
        "RAW_K33",
        "RAW_K34",
        "RAW_K35",
        "RAW_K36",
        "MDL_MASS",
    ];

    #[test]
    fn names_are_unique_short_and_indices_stable() {
        for (i, p) in PARAMS.iter().enumerate() {
            assert!(p.name.len() <= 16 && !p.name.is_empty(), "{}", p.name);
            assert!(p.name.bytes().all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_'));
            for q in &PARAMS[i + 1..] {
                assert_ne!(p.name, q.name);
            }
            assert!(p.min <= p.default && p.default <= p.max, "{} default out of range", p.name);
            #[cfg(feature = "std")]
            assert!(!p.doc.is_empty());
            assert!(!p.group.is_empty());
            if p.ty == ParamType::Int32 {
                assert_eq!(p.default.fract(), 0.0);
            }
        }
        assert!(PARAMS.len() >= FROZEN.len());
        for (i, name) in FROZEN.iter().enumerate() {
            assert_eq!(PARAMS[i].name, *name, "index {i} moved");
        }
        assert_eq!(PARAMS[PP_OMEGA_N.0].name, "PP_OMEGA_N");
        assert_eq!(PARAMS[THR_HOVER.0].name, "THR_HOVER");
    }

    #[test]
    fn bad_values_are_refused_and_leave_the_old_value() {
        let mut s = ParamSet::default();
        assert_eq!(s.set(PP_OMEGA_N, f32::NAN), Err(ParamError::NotFinite));
        assert_eq!(s.set(PP_OMEGA_N, f32::INFINITY), Err(ParamError::NotFinite));
        assert!(matches!(s.set(PP_OMEGA_N, 100.0), Err(ParamError::OutOfRange { .. })));
        assert_eq!(s.set(CTRL_TYPE, 1.5), Err(ParamError::NotAnInteger));
        assert_eq!(s.f32(PP_OMEGA_N), 10.0);
        assert_eq!(s.set(CTRL_TYPE, 2.0), Ok(ParamValue::Int(2)));
        assert_eq!(find("nope"), None);
        assert_eq!(find_bytes(b"PP_ZETA\0\0\0\0\0\0\0\0\0"), Some(PP_ZETA));
    }

    #[test]
    fn storage_round_trips_and_rejects_corruption() {
        let mut s = ParamSet::default();
        s.set(PP_OMEGA_N, 12.5).unwrap();
        s.set(CTRL_TYPE, 3.0).unwrap();
        let mut buf = [0u8; ParamSet::encoded_len()];
        let n = s.encode(&mut buf).unwrap();
        let mut back = ParamSet::default();
        assert_eq!(back.decode(&buf[..n]), Some(PARAMS.len()));
        assert_eq!(back, s);
        buf[20] ^= 0x40;
        let mut other = ParamSet::default();
        assert_eq!(other.decode(&buf[..n]), None, "a flipped bit must be caught by the CRC");
        assert_eq!(other, ParamSet::default());
        assert_eq!(other.decode(&buf[..10]), None);
    }

    #[test]
    fn an_image_followed_by_more_data_still_loads_and_tells_its_length() {
        let mut buf = [0xA5u8; ParamSet::encoded_len() + 48];
        let n = ParamSet::default().encode(&mut buf).unwrap();
        assert_eq!(ParamSet::image_len(&buf), Some(n));
        assert_eq!(ParamSet::default().decode(&buf), Some(PARAMS.len()), "trailing data is not the image's");
        buf[n - 1] ^= 1;
        assert_eq!(ParamSet::image_len(&buf), None);
        assert_eq!(ParamSet::image_len(&buf[..n - 1]), None);
    }

    #[test]
    fn crc32_is_ieee_and_streams() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        let mut c = Crc32::new();
        c.update(b"1234");
        c.update(b"");
        c.update(b"56789");
        assert_eq!(c.finish(), 0xCBF4_3926);
    }
}

//! From a parameter set to what the core flies: the commander's and the
//! estimator's settings ([`Tuning`], typed, not looked up by name) and each
//! control chain's law, designed ([`PlusLaw`], [`switching`]).
//!
//! Everything here is a pure function of the parameters and the airframe
//! model: a set that cannot be designed is refused here, before anything
//! changes on the vehicle.

use crate::commander::rc::RcCalibration;
use crate::control::loop_check::{check_gains, check_pid};
use crate::control::pid::{AxisPid, PidConfig};
use crate::control::scheduled::Switching;
use crate::control::state_feedback::{
    Gains, IntegralAction, lqr_gains, pole_placement_gains, raw_gains, robust_lqr_gains, tvlqr_gains,
};
use common::design::attitude::{AttitudeParams, LqrWeights, TvStart, yaw_reaction_s};
use common::design::sylvester::SecondOrder;
use common::matrix::Mat;
use common::param::{self as p, ParamError, ParamId, ParamSet, controller};

const DEG: f32 = core::f32::consts::PI / 180.0;
/// Standard gravity, for the rotors' thrust in hover.
const GRAVITY_M_S2: f32 = 9.80665;

/// Limits and settings read from parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tuning {
    pub angle_max_rad: f32,
    pub rate_max_rad_s: f32,
    pub yaw_rate_max_rad_s: f32,
    pub arm_max_tilt_rad: f32,
    pub arm_thrust_max: f32,
    pub fs_rc_timeout_s: f32,
    pub fs_gcs_timeout_s: f32,
    pub fs_gcs_enable: bool,
    pub fs_descent_thrust: f32,
    pub fs_descent_time_s: f32,
    pub offboard_loss_s: f32,
    pub disarm_preflight_s: f32,
    pub disarm_land_s: f32,
    pub rc_map: [usize; 4],
    /// The kill switch's channel (RC_MAP_KILL), 0-based.
    pub kill_channel: Option<usize>,
    /// The controller switch's channel (RC_MAP_CTRL), 0-based.
    pub controller_channel: Option<usize>,
    pub battery: crate::commander::battery::BatteryConfig,
    pub rc: RcCalibration,
    pub est_kp: f32,
    pub est_kp_ground: f32,
    pub est_ki: f32,
    pub thrust_hover: f32,
}

impl Tuning {
    pub fn from_params(ps: &ParamSet) -> Self {
        let ch = |id| (ps.i32(id).clamp(1, 6) - 1) as usize;
        let switch = |id| (ps.i32(id) > 0).then(|| ch(id));
        Self {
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
            kill_channel: switch(p::RC_MAP_KILL),
            controller_channel: switch(p::RC_MAP_CTRL),
            battery: crate::commander::battery::BatteryConfig {
                cells: ps.i32(p::BAT_N_CELLS) as u8,
                low_v: ps.f32(p::BAT_LOW_V),
                critical_v: ps.f32(p::BAT_CRIT_V),
                divider: ps.f32(p::BAT_V_DIV),
                resistance_ohm: ps.f32(p::BAT_R_INT),
                current_per_thrust: ps.f32(p::BAT_I_K),
            },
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
}

/// The model the laws are designed on (MDL_*), at the vehicle's sample time.
pub fn model(ps: &ParamSet, sample_time_s: f32) -> AttitudeParams<f32> {
    AttitudeParams {
        arm_length_m: ps.f32(p::MDL_ARM),
        inertia_kg_m2: [ps.f32(p::MDL_IXX), ps.f32(p::MDL_IYY), ps.f32(p::MDL_IZZ)],
        rotor_inertia_kg_m2: ps.f32(p::MDL_JR),
        sample_time_s,
        motor_time_constant_s: ps.f32(p::MDL_TAU_M),
        yaw_reaction_s: yaw_reaction_s(
            ps.f32(p::MDL_JR),
            ps.f32(p::MDL_KD),
            ps.f32(p::MDL_KT),
            ps.f32(p::MDL_MASS) * GRAVITY_M_S2 / 4.0,
        ),
    }
}

/// The yaw torque per unit of rotor thrust the mixer allocates with, d/b [m].
pub fn yaw_per_thrust_m(ps: &ParamSet) -> f32 {
    ps.f32(p::MDL_KD) / ps.f32(p::MDL_KT)
}

/// The "+" quad's law a parameter set selects, designed.
// No heap on the vehicle: the larger variant lives in place.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum PlusLaw {
    StateFeedback(Gains, IntegralAction),
    Pid(PidConfig),
}

/// Design the "+" quad's law for CTRL_TYPE on the airframe's model.
pub fn plus_law(ps: &ParamSet, ap: &AttitudeParams<f32>) -> Result<PlusLaw, ParamError> {
    let ctrl_type = ps.i32(p::CTRL_TYPE);
    if ctrl_type == controller::SCHEDULED {
        return Err(ParamError::Locked("4 (scheduled LQR) is quad-tilt's"));
    }
    if ctrl_type == controller::PID {
        let cfg = pid_config(ps, ap);
        check_pid(ap, &cfg)?;
        return Ok(PlusLaw::Pid(cfg));
    }
    let w = LqrWeights {
        q_angle: ps.f32(p::LQR_Q_ANG),
        q_rate: ps.f32(p::LQR_Q_RATE),
        r: ps.f32(p::LQR_R),
        r_yaw: ps.f32(p::LQR_R_YAW),
    };
    let poles = SecondOrder { omega_n_rad_s: ps.f32(p::PP_OMEGA_N) as f64, zeta: ps.f32(p::PP_ZETA) as f64 };
    if ctrl_type == controller::RAW {
        let k = Mat::from_rows(core::array::from_fn(|i| core::array::from_fn(|j| ps.f32(RAW_K[i][j]))));
        return Ok(PlusLaw::StateFeedback(raw_gains(ap, k)?, integral(ps)));
    }
    let gains = match ctrl_type {
        controller::LQR => lqr_gains(ap, w),
        controller::ROBUST_LQR => robust_lqr_gains(ap, w, ps.f32(p::LQR_DECAY)),
        controller::TVLQR => {
            let start = if ps.i32(p::TVLQR_INIT) == 1 { TvStart::Forward } else { TvStart::Dare };
            tvlqr_gains(ap, w, start)
        }
        _ => pole_placement_gains(ap, poles),
    }
    .map_err(|_| ParamError::DesignFailed)?;
    // The time-varying LQR is checked where it returns to at rest: its
    // steady-state (DARE) gain.
    let hover = match &gains {
        Gains::TimeVarying(_) => match tvlqr_gains(ap, w, TvStart::Dare) {
            Ok(Gains::TimeVarying(tv)) => Some(core::array::from_fn(|i| [tv.k()[(i, 2 * i)], tv.k()[(i, 2 * i + 1)]])),
            _ => return Err(ParamError::DesignFailed),
        },
        _ => None,
    };
    check_gains(ap, &gains, hover)?;
    Ok(PlusLaw::StateFeedback(gains, integral(ps)))
}

/// RAW_K11 .. RAW_K36 by row (input) and column (state).
const RAW_K: [[ParamId; 6]; 3] = [
    [p::RAW_K11, p::RAW_K12, p::RAW_K13, p::RAW_K14, p::RAW_K15, p::RAW_K16],
    [p::RAW_K21, p::RAW_K22, p::RAW_K23, p::RAW_K24, p::RAW_K25, p::RAW_K26],
    [p::RAW_K31, p::RAW_K32, p::RAW_K33, p::RAW_K34, p::RAW_K35, p::RAW_K36],
];

fn integral(ps: &ParamSet) -> IntegralAction {
    IntegralAction {
        enabled: ps.i32(p::CTRL_INT_EN) != 0,
        rate_per_s: ps.f32(p::CTRL_INT_RATE),
        max: ps.f32(p::CTRL_INT_MAX),
    }
}

/// The thrust-vectoring quad's switching rule (its gains are the table's).
pub fn switching(ps: &ParamSet) -> Result<Switching, ParamError> {
    if ps.i32(p::CTRL_TYPE) != controller::SCHEDULED {
        return Err(ParamError::Locked("quad-tilt flies only 4, scheduled LQR"));
    }
    Ok(Switching {
        rho2: ps.f32(p::SCHED_RHO2),
        margin: ps.f32(p::SCHED_MARGIN),
        dwell_samples: ps.i32(p::SCHED_DWELL).max(1) as u32,
    })
}

/// The cascaded PID's gains and limits.
pub fn pid_config(ps: &ParamSet, ap: &AttitudeParams<f32>) -> PidConfig {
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

//! Attitude controllers: each a struct with its gains and state, a pure
//! `step(setpoint, state, dt) -> control inputs` and `reset()`.
//!
//! Outputs are the control inputs of `common::mixer`:
//! `[U_roll N, U_pitch N, U_yaw N m]` (body torque `[l U_roll, l U_pitch, U_yaw]`).
//! - [`state_feedback`]: the thesis's laws `u = -K (x - x_sp)` per axis, with
//!   gains from pole placement, steady-state DLQR, or the time-varying LQR
//!   updated every sample; optional integral action;
//! - [`pid`]: cascaded angle-P / rate-PID baseline;
//! - [`scheduled`]: document 001's gain-scheduled LQR of the thrust-vectoring
//!   quad, whose outputs are rotor speeds and tilts instead.

pub mod loop_check;
pub mod pid;
pub mod scheduled;
pub mod state_feedback;

use common::frame::Vec3;
use common::mixer::Saturation;

/// What the attitude loop is asked to hold.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeSetpoint {
    /// Roll, pitch, yaw (Euler Z-Y-X, FRD/NED).
    pub euler_rad: Vec3<f32>,
    /// Body rate feed-forward (rate reference of the state-feedback laws).
    pub rate_frd_rad_s: Vec3<f32>,
    /// Normalised collective thrust, 0..1 of the rotors' full thrust.
    pub thrust: f32,
}

/// What the attitude loop measures.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeState {
    pub euler_rad: Vec3<f32>,
    pub rate_frd_rad_s: Vec3<f32>,
    /// Angular momentum of the rotors about +z_frd (for the time-varying LQR).
    pub rotor_momentum_z: f32,
}

/// Control inputs `[U_roll, U_pitch, U_yaw]`.
pub type ControlInputs = [f32; 3];

/// Angle error of each axis, wrapped to (-pi, pi].
pub fn angle_error(state: &AttitudeState, sp: &AttitudeSetpoint) -> Vec3<f32> {
    let mut e = [0.0; 3];
    for i in 0..3 {
        e[i] = common::frame::wrap_pi(state.euler_rad[i] - sp.euler_rad[i]);
    }
    e
}

/// Whether the mixer limited an axis in the last sample: integrators hold.
pub fn axis_saturated(sat: &Saturation, axis: usize) -> bool {
    match axis {
        0 | 1 => sat.roll_pitch || sat.collective,
        _ => sat.yaw || sat.roll_pitch,
    }
}

//! Newton-Euler 6-DOF rigid body with four fixed rotors (model.md, document
//! 000 corrections 3-6), written in FRD/NED so it needs no per-equation sign
//! changes: rotor geometry comes from [`crate::airframe::PLUS_ROTORS`].
//!
//! Translational: `m vdot_ned = m g e_z + R_ned_frd (-T e_z - D v_xy_frd) + F_dist`
//! (D: rotor drag, against the body's horizontal velocity).
//! Rotational: `I wdot = tau_rotors + tau_dist - w x (I w) - w x h_rotors -
//! Jr sum(s_i Omegadot_i) e_z`, where `h_rotors = Jr sum(s_i Omega_i) e_z` is
//! the rotors' angular momentum (s_i = +1 clockwise seen from above).
//!
//! Rotors follow their commanded speed with a first-order lag.

use crate::airframe::Airframe;
use crate::frame::{Quat, Vec3, add, cross, scale};

/// The plant's continuous state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBodyState {
    pub position_ned_m: Vec3<f64>,
    pub velocity_ned_m_s: Vec3<f64>,
    /// Attitude `q_ned_frd` (rotates body vectors into NED).
    pub attitude: Quat<f64>,
    pub rate_frd_rad_s: Vec3<f64>,
    /// Rotor speed magnitudes, rotors 1..4.
    pub rotor_speed_rad_s: [f64; 4],
}

impl Default for RigidBodyState {
    fn default() -> Self {
        Self {
            position_ned_m: [0.0; 3],
            velocity_ned_m_s: [0.0; 3],
            attitude: Quat::identity(),
            rate_frd_rad_s: [0.0; 3],
            rotor_speed_rad_s: [0.0; 4],
        }
    }
}

/// Time derivative of [`RigidBodyState`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateDerivative {
    pub velocity_ned_m_s: Vec3<f64>,
    pub accel_ned_m_s2: Vec3<f64>,
    pub attitude_dot: [f64; 4],
    pub rate_dot_frd_rad_s2: Vec3<f64>,
    pub rotor_accel_rad_s2: [f64; 4],
}

/// External inputs held constant over one integration step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// Rotor speeds the ESCs drive toward (steady state of the commands).
    pub rotor_speed_target_rad_s: [f64; 4],
    pub force_ned_n: Vec3<f64>,
    pub torque_frd_n_m: Vec3<f64>,
}

/// Rotor forces and moments on the body, in FRD, at given rotor speeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorWrench {
    /// Total thrust magnitude (along -z_frd).
    pub thrust_n: f64,
    pub torque_frd_n_m: Vec3<f64>,
    /// Net rotor angular momentum about +z_frd.
    pub momentum_z_frd: f64,
}

/// Thrust, torques and angular momentum of the rotors.
pub fn rotor_wrench(af: &Airframe, rotor_speed_rad_s: &[f64; 4]) -> RotorWrench {
    let mut thrust = 0.0;
    let mut torque = [0.0; 3];
    let mut momentum = 0.0;
    for (def, &w) in af.rotors().iter().zip(rotor_speed_rad_s) {
        let f = af.thrust_coeff_n_s2_rad2 * w * w;
        let s = def.spin.sign_z_frd();
        let [dx, dy] = def.direction_frd;
        let r = [dx * af.arm_length_m, dy * af.arm_length_m, 0.0];
        // r x (0, 0, -f), plus the drag reaction opposite to the spin.
        torque = add(torque, cross(r, [0.0, 0.0, -f]));
        torque[2] -= s * af.drag_coeff_n_m_s2_rad2 * w * w;
        thrust += f;
        momentum += s * af.rotor_inertia_kg_m2 * w;
    }
    RotorWrench { thrust_n: thrust, torque_frd_n_m: torque, momentum_z_frd: momentum }
}

/// The state derivative (the equations of motion).
pub fn derivative(af: &Airframe, s: &RigidBodyState, u: &Inputs) -> StateDerivative {
    let wrench = rotor_wrench(af, &s.rotor_speed_rad_s);
    let mut rotor_accel = [0.0; 4];
    let mut spin_accel_z = 0.0;
    for i in 0..4 {
        rotor_accel[i] = (u.rotor_speed_target_rad_s[i] - s.rotor_speed_rad_s[i]) / af.motor_time_constant_s;
        spin_accel_z += af.rotors()[i].spin.sign_z_frd() * rotor_accel[i];
    }
    // Rotor drag acts in the rotor plane against the body's velocity.
    let v_frd = s.attitude.rotate_inv(s.velocity_ned_m_s);
    let d = af.rotor_drag_n_s_m;
    let thrust_ned = s.attitude.rotate([-d * v_frd[0], -d * v_frd[1], -wrench.thrust_n]);
    let m = af.mass_kg;
    let accel = [
        (thrust_ned[0] + u.force_ned_n[0]) / m,
        (thrust_ned[1] + u.force_ned_n[1]) / m,
        af.gravity_m_s2 + (thrust_ned[2] + u.force_ned_n[2]) / m,
    ];
    let w = s.rate_frd_rad_s;
    let inertia = af.inertia_kg_m2;
    let iw = [inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]];
    let h = [0.0, 0.0, wrench.momentum_z_frd];
    let mut tau = add(wrench.torque_frd_n_m, u.torque_frd_n_m);
    tau = add(tau, scale(cross(w, add(iw, h)), -1.0));
    tau[2] -= af.rotor_inertia_kg_m2 * spin_accel_z;
    StateDerivative {
        velocity_ned_m_s: s.velocity_ned_m_s,
        accel_ned_m_s2: accel,
        attitude_dot: s.attitude.derivative(w),
        rate_dot_frd_rad_s2: [tau[0] / inertia[0], tau[1] / inertia[1], tau[2] / inertia[2]],
        rotor_accel_rad_s2: rotor_accel,
    }
}

impl RigidBodyState {
    /// `self + h * d` (one Runge-Kutta stage).
    pub fn advanced(&self, d: &StateDerivative, h: f64) -> Self {
        let q = self.attitude.to_array();
        let mut qn = [0.0; 4];
        for i in 0..4 {
            qn[i] = q[i] + h * d.attitude_dot[i];
        }
        let mut rotors = self.rotor_speed_rad_s;
        for i in 0..4 {
            rotors[i] += h * d.rotor_accel_rad_s2[i];
        }
        Self {
            position_ned_m: add(self.position_ned_m, scale(d.velocity_ned_m_s, h)),
            velocity_ned_m_s: add(self.velocity_ned_m_s, scale(d.accel_ned_m_s2, h)),
            attitude: Quat::from_array(qn),
            rate_frd_rad_s: add(self.rate_frd_rad_s, scale(d.rate_dot_frd_rad_s2, h)),
            rotor_speed_rad_s: rotors,
        }
    }
}

/// One classical fourth-order Runge-Kutta step of length `h` with inputs held.
pub fn rk4_step(af: &Airframe, s: &RigidBodyState, u: &Inputs, h: f64) -> RigidBodyState {
    let k1 = derivative(af, s, u);
    let k2 = derivative(af, &s.advanced(&k1, h / 2.0), u);
    let k3 = derivative(af, &s.advanced(&k2, h / 2.0), u);
    let k4 = derivative(af, &s.advanced(&k3, h), u);
    let mut combined = StateDerivative::default();
    let mix = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
    for i in 0..3 {
        combined.velocity_ned_m_s[i] =
            mix(k1.velocity_ned_m_s[i], k2.velocity_ned_m_s[i], k3.velocity_ned_m_s[i], k4.velocity_ned_m_s[i]);
        combined.accel_ned_m_s2[i] =
            mix(k1.accel_ned_m_s2[i], k2.accel_ned_m_s2[i], k3.accel_ned_m_s2[i], k4.accel_ned_m_s2[i]);
        combined.rate_dot_frd_rad_s2[i] = mix(
            k1.rate_dot_frd_rad_s2[i],
            k2.rate_dot_frd_rad_s2[i],
            k3.rate_dot_frd_rad_s2[i],
            k4.rate_dot_frd_rad_s2[i],
        );
    }
    for i in 0..4 {
        combined.attitude_dot[i] = mix(k1.attitude_dot[i], k2.attitude_dot[i], k3.attitude_dot[i], k4.attitude_dot[i]);
        combined.rotor_accel_rad_s2[i] =
            mix(k1.rotor_accel_rad_s2[i], k2.rotor_accel_rad_s2[i], k3.rotor_accel_rad_s2[i], k4.rotor_accel_rad_s2[i]);
    }
    let mut next = s.advanced(&combined, h);
    next.attitude = next.attitude.normalized();
    next
}

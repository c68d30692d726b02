//! The thrust-vectoring quadrotor of document 001 (`quad-tilt`): each rotor
//! tilts radially by `alpha_i` on a servo, spins at a signed speed, and
//! pushes `k_p Omega^2` along its tilted axis (model.md, document 001
//! corrections 1-2).
//!
//! The document's equations are written in its body frame, z up (FLU: x
//! forward, y left). They are kept in that frame here, where each one can be
//! checked against the text, and the resulting force and moment are turned
//! into FRD once ([`frd_from_zup`], a half turn about x, which preserves
//! cross products and the diagonal inertia). Integration is in FRD/NED like
//! the "+" plant's.
//!
//! - thrust axis `n_i = [cos g_i sin a_i, sin g_i sin a_i, cos a_i]`, rotor i
//!   at `g_i = 0, 90, 180, 270 deg` (front, left, rear, right), at `l` from the
//!   centre, in the plane of the centre of gravity;
//! - thrust `F_T = sum k_p Omega_i^2 n_i`, moment `sum r_i x F_i`;
//! - propeller drag moment `-b sum Omega_i |Omega_i| n_i` (signed speeds;
//!   positive is counter-clockwise seen from above);
//! - gyroscopic moment `-omega x h`, `h = J_M sum Omega_i n_i` (the physical
//!   sign; eqs 9-11 print `+omega x h`);
//! - linear body drag `-k_d v_body`;
//! - servos: first-order lag with a rate limit, tilt within `+-alpha_max`
//!   (a time constant of 0: tilts as commanded);
//!   rotor speeds: first-order lag (0 = the document's quasi-static rotors);
//! - optionally the yaw rate held at zero ([`TiltPlant::with_yaw_rate_held`]),
//!   the setting in which document 001's four-state LQRs fly its scenarios.
//!
//! ```
//! use common::plant::tiltrotor::{TiltAirframe, TiltPlant, TiltState};
//! let af = TiltAirframe::quad_tilt();
//! let w = af.hover_rotor_speed_rad_s();
//! let mut plant = TiltPlant::new(af, TiltState::hovering([w, -w, w, -w]));
//! plant.run_for(1.0);
//! assert!(plant.state().velocity_ned_m_s[2].abs() < 1e-9);
//! ```

use crate::airframe::Source::{self, Assumed, Document};
use crate::airframe::Spin;
use crate::frame::{Euler, Quat, Vec3, add, cross, frd_from_zup, scale};

/// One rotor of the tilt quad: where its arm points and which way it turns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltRotor {
    /// Azimuth of the arm from body x, counter-clockwise seen from above (z-up).
    pub azimuth_rad: f64,
    pub spin: Spin,
}

impl TiltRotor {
    /// The sign of this rotor's speed in the document's z-up convention:
    /// `+1` counter-clockwise seen from above.
    pub const fn speed_sign(&self) -> f64 {
        -self.spin.sign_z_frd()
    }
}

/// The four rotors, as [`crate::airframe::PLUS_ROTORS`] lists the "+" quad's:
/// at 90 deg steps, rotors 1 and 3 turning counter-clockwise.
pub const TILT_ROTORS: [TiltRotor; 4] = [
    TiltRotor { azimuth_rad: 0.0, spin: Spin::CounterClockwise },
    TiltRotor { azimuth_rad: core::f64::consts::FRAC_PI_2, spin: Spin::Clockwise },
    TiltRotor { azimuth_rad: core::f64::consts::PI, spin: Spin::CounterClockwise },
    TiltRotor { azimuth_rad: 3.0 * core::f64::consts::FRAC_PI_2, spin: Spin::Clockwise },
];

/// The physical parameters of `quad-tilt`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltAirframe {
    pub mass_kg: f64,
    pub gravity_m_s2: f64,
    /// k_p: thrust per squared rotor speed.
    pub thrust_coeff: f64,
    /// b: propeller drag moment per squared rotor speed.
    pub drag_coeff: f64,
    pub arm_length_m: f64,
    /// Principal moments of inertia (the same about FLU and FRD axes).
    pub inertia_kg_m2: [f64; 3],
    /// J_M: rotor inertia about its spin axis.
    pub rotor_inertia_kg_m2: f64,
    /// k_d: linear drag on each body axis.
    pub body_drag_n_s_m: f64,
    pub rotor_speed_max_rad_s: f64,
    pub tilt_max_rad: f64,
    pub servo_rate_max_rad_s: f64,
    pub servo_time_constant_s: f64,
    /// 0: the rotors take their commanded speed at once.
    pub motor_time_constant_s: f64,
    pub sample_time_s: f64,
}

/// A parameter of [`TiltAirframe`] with its unit and where it comes from.
#[derive(Clone, Copy, Debug)]
pub struct TiltField {
    pub key: &'static str,
    pub unit: &'static str,
    pub source: Source,
    pub get: fn(&TiltAirframe) -> f64,
}

const RATIOS: &str = "model.md: Table 2 fixes only m g / k_p = 1.583e5 (rad/s)^2 and b / (l k_p) = 0.1688; \
                      the rest is the complete airframe model.md proposes";

/// Every parameter of `quad-tilt`, tagged.
pub const TILT_FIELDS: &[TiltField] = &[
    TiltField { key: "mass_kg", unit: "kg", source: Assumed(RATIOS), get: |a| a.mass_kg },
    TiltField { key: "gravity_m_s2", unit: "m/s^2", source: Document("sec. 3"), get: |a| a.gravity_m_s2 },
    TiltField { key: "thrust_coeff", unit: "N/(rad/s)^2", source: Assumed(RATIOS), get: |a| a.thrust_coeff },
    TiltField { key: "drag_coeff", unit: "N m/(rad/s)^2", source: Assumed(RATIOS), get: |a| a.drag_coeff },
    TiltField { key: "arm_length_m", unit: "m", source: Assumed(RATIOS), get: |a| a.arm_length_m },
    TiltField { key: "inertia_xx", unit: "kg m^2", source: Assumed(RATIOS), get: |a| a.inertia_kg_m2[0] },
    TiltField { key: "inertia_yy", unit: "kg m^2", source: Assumed(RATIOS), get: |a| a.inertia_kg_m2[1] },
    TiltField { key: "inertia_zz", unit: "kg m^2", source: Assumed(RATIOS), get: |a| a.inertia_kg_m2[2] },
    TiltField { key: "rotor_inertia", unit: "kg m^2", source: Assumed(RATIOS), get: |a| a.rotor_inertia_kg_m2 },
    TiltField { key: "body_drag", unit: "N s/m", source: Assumed(RATIOS), get: |a| a.body_drag_n_s_m },
    TiltField {
        key: "rotor_speed_max",
        unit: "rad/s",
        source: Document("eqs 20-21: |Omega| <= 500 rad/s"),
        get: |a| a.rotor_speed_max_rad_s,
    },
    TiltField {
        key: "tilt_max",
        unit: "rad",
        source: Document("eqs 20-21: |alpha| <= 80 deg"),
        get: |a| a.tilt_max_rad,
    },
    TiltField {
        key: "servo_rate_max",
        unit: "rad/s",
        source: Assumed("a hobby servo of 0.1 s per 60 deg; the document's tilts are quasi-static"),
        get: |a| a.servo_rate_max_rad_s,
    },
    TiltField {
        key: "servo_time_constant",
        unit: "s",
        source: Assumed("a small digital servo's position loop"),
        get: |a| a.servo_time_constant_s,
    },
    TiltField {
        key: "motor_time_constant",
        unit: "s",
        source: Document("sec. 1: quasi-static rotors, Omega_dot = 0"),
        get: |a| a.motor_time_constant_s,
    },
    TiltField { key: "sample_time", unit: "s", source: Document("eq 29: Ts = 10 ms"), get: |a| a.sample_time_s },
];

impl TiltAirframe {
    /// Rotor speed at which four untilted rotors carry the weight.
    pub fn hover_rotor_speed_rad_s(&self) -> f64 {
        libm::sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff))
    }

    /// The values of model.md for document 001.
    pub const fn quad_tilt() -> Self {
        Self {
            mass_kg: 1.0,
            gravity_m_s2: 9.81,
            thrust_coeff: 6.2e-5,
            drag_coeff: 3.14e-6,
            arm_length_m: 0.30,
            inertia_kg_m2: [0.020, 0.020, 0.038],
            rotor_inertia_kg_m2: 2.0e-4,
            body_drag_n_s_m: 0.1,
            rotor_speed_max_rad_s: 500.0,
            tilt_max_rad: 80.0 * core::f64::consts::PI / 180.0,
            servo_rate_max_rad_s: 10.47,
            servo_time_constant_s: 0.02,
            motor_time_constant_s: 0.0,
            sample_time_s: 0.01,
        }
    }

    /// Rotor i's thrust axis in the z-up body frame.
    pub fn thrust_axis_zup(i: usize, tilt_rad: f64) -> Vec3<f64> {
        let (sg, cg) = libm::sincos(TILT_ROTORS[i].azimuth_rad);
        let (sa, ca) = libm::sincos(tilt_rad);
        [cg * sa, sg * sa, ca]
    }

    /// Rotor i's position in the z-up body frame.
    pub fn rotor_position_zup(&self, i: usize) -> Vec3<f64> {
        let (sg, cg) = libm::sincos(TILT_ROTORS[i].azimuth_rad);
        [self.arm_length_m * cg, self.arm_length_m * sg, 0.0]
    }

    /// Force and moment of the rotors in the z-up body frame, at body rates
    /// `rate_zup` (eqs 3, 7, 8-12 corrected).
    pub fn rotor_wrench_zup(
        &self,
        rotor_speed_rad_s: &[f64; 4],
        tilt_rad: &[f64; 4],
        rate_zup_rad_s: Vec3<f64>,
    ) -> (Vec3<f64>, Vec3<f64>) {
        let mut force = [0.0; 3];
        let mut moment = [0.0; 3];
        let mut momentum = [0.0; 3];
        for i in 0..4 {
            let n = Self::thrust_axis_zup(i, tilt_rad[i]);
            let w = rotor_speed_rad_s[i];
            let thrust = scale(n, self.thrust_coeff * w * w);
            force = add(force, thrust);
            moment = add(moment, cross(self.rotor_position_zup(i), thrust));
            moment = add(moment, scale(n, -self.drag_coeff * w * w.abs()));
            momentum = add(momentum, scale(n, self.rotor_inertia_kg_m2 * w));
        }
        let gyro = scale(cross(rate_zup_rad_s, momentum), -1.0);
        (force, add(moment, gyro))
    }
}

/// The plant's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltState {
    pub position_ned_m: Vec3<f64>,
    pub velocity_ned_m_s: Vec3<f64>,
    /// `q_ned_frd`.
    pub attitude: Quat<f64>,
    pub rate_frd_rad_s: Vec3<f64>,
    /// Signed (z-up convention: positive counter-clockwise seen from above).
    pub rotor_speed_rad_s: [f64; 4],
    pub tilt_rad: [f64; 4],
}

impl TiltState {
    /// Level, at rest, rotors at `rotor_speed_rad_s`, untilted.
    pub fn hovering(rotor_speed_rad_s: [f64; 4]) -> Self {
        Self {
            position_ned_m: [0.0, 0.0, -10.0],
            velocity_ned_m_s: [0.0; 3],
            attitude: Quat::identity(),
            rate_frd_rad_s: [0.0; 3],
            rotor_speed_rad_s,
            tilt_rad: [0.0; 4],
        }
    }

    /// Attitude as FRD Euler angles (what MAVLink reports).
    pub fn euler_frd(&self) -> Euler<f64> {
        self.attitude.to_euler()
    }

    fn advanced(&self, d: &TiltState, h: f64) -> Self {
        let q = self.attitude.to_array();
        let dq = d.attitude.to_array();
        Self {
            position_ned_m: add(self.position_ned_m, scale(d.position_ned_m, h)),
            velocity_ned_m_s: add(self.velocity_ned_m_s, scale(d.velocity_ned_m_s, h)),
            attitude: Quat::from_array(core::array::from_fn(|i| q[i] + h * dq[i])),
            rate_frd_rad_s: add(self.rate_frd_rad_s, scale(d.rate_frd_rad_s, h)),
            rotor_speed_rad_s: core::array::from_fn(|i| self.rotor_speed_rad_s[i] + h * d.rotor_speed_rad_s[i]),
            tilt_rad: core::array::from_fn(|i| self.tilt_rad[i] + h * d.tilt_rad[i]),
        }
    }
}

/// Commands held over a sample, plus the world's push.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TiltInputs {
    pub rotor_speed_cmd_rad_s: [f64; 4],
    pub tilt_cmd_rad: [f64; 4],
    pub force_ned_n: Vec3<f64>,
    pub torque_frd_n_m: Vec3<f64>,
    /// A constraint holds the yaw rate (see [`TiltPlant::with_yaw_rate_held`]).
    pub yaw_rate_held: bool,
}

/// The time derivative of the state (in the state's own layout).
pub fn derivative(af: &TiltAirframe, s: &TiltState, u: &TiltInputs) -> TiltState {
    let rate_zup = frd_from_zup(s.rate_frd_rad_s); // the half turn is its own inverse
    let (force_zup, moment_zup) = af.rotor_wrench_zup(&s.rotor_speed_rad_s, &s.tilt_rad, rate_zup);
    let v_frd = s.attitude.rotate_inv(s.velocity_ned_m_s);
    let force_frd = add(frd_from_zup(force_zup), scale(v_frd, -af.body_drag_n_s_m));
    let mut accel = scale(add(s.attitude.rotate(force_frd), u.force_ned_n), 1.0 / af.mass_kg);
    accel[2] += af.gravity_m_s2;
    let w = s.rate_frd_rad_s;
    let j = af.inertia_kg_m2;
    let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    let net = add(add(frd_from_zup(moment_zup), u.torque_frd_n_m), scale(cross(w, jw), -1.0));
    let rate_dot = [net[0] / j[0], net[1] / j[1], if u.yaw_rate_held { 0.0 } else { net[2] / j[2] }];
    let limit = af.rotor_speed_max_rad_s;
    let tilt_limit = af.tilt_max_rad;
    let rotor_dot = core::array::from_fn(|i| {
        let target = u.rotor_speed_cmd_rad_s[i].clamp(-limit, limit);
        if af.motor_time_constant_s > 0.0 { (target - s.rotor_speed_rad_s[i]) / af.motor_time_constant_s } else { 0.0 }
    });
    let tilt_dot = core::array::from_fn(|i| {
        let target = u.tilt_cmd_rad[i].clamp(-tilt_limit, tilt_limit);
        if af.servo_time_constant_s <= 0.0 {
            return 0.0;
        }
        ((target - s.tilt_rad[i]) / af.servo_time_constant_s).clamp(-af.servo_rate_max_rad_s, af.servo_rate_max_rad_s)
    });
    TiltState {
        position_ned_m: s.velocity_ned_m_s,
        velocity_ned_m_s: accel,
        attitude: Quat::from_array(s.attitude.derivative(w)),
        rate_frd_rad_s: rate_dot,
        rotor_speed_rad_s: rotor_dot,
        tilt_rad: tilt_dot,
    }
}

/// One RK4 step of `h` with the inputs held.
pub fn rk4_step(af: &TiltAirframe, s: &TiltState, u: &TiltInputs, h: f64) -> TiltState {
    let k1 = derivative(af, s, u);
    let k2 = derivative(af, &s.advanced(&k1, h / 2.0), u);
    let k3 = derivative(af, &s.advanced(&k2, h / 2.0), u);
    let k4 = derivative(af, &s.advanced(&k3, h), u);
    let mut k = k1;
    let sum = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
    for i in 0..3 {
        k.position_ned_m[i] =
            sum(k1.position_ned_m[i], k2.position_ned_m[i], k3.position_ned_m[i], k4.position_ned_m[i]);
        k.velocity_ned_m_s[i] =
            sum(k1.velocity_ned_m_s[i], k2.velocity_ned_m_s[i], k3.velocity_ned_m_s[i], k4.velocity_ned_m_s[i]);
        k.rate_frd_rad_s[i] =
            sum(k1.rate_frd_rad_s[i], k2.rate_frd_rad_s[i], k3.rate_frd_rad_s[i], k4.rate_frd_rad_s[i]);
    }
    let (q1, q2, q3, q4) =
        (k1.attitude.to_array(), k2.attitude.to_array(), k3.attitude.to_array(), k4.attitude.to_array());
    k.attitude = Quat::from_array(core::array::from_fn(|i| sum(q1[i], q2[i], q3[i], q4[i])));
    for i in 0..4 {
        k.rotor_speed_rad_s[i] =
            sum(k1.rotor_speed_rad_s[i], k2.rotor_speed_rad_s[i], k3.rotor_speed_rad_s[i], k4.rotor_speed_rad_s[i]);
        k.tilt_rad[i] = sum(k1.tilt_rad[i], k2.tilt_rad[i], k3.tilt_rad[i], k4.tilt_rad[i]);
    }
    let mut next = s.advanced(&k, h);
    next.attitude = next.attitude.normalized();
    next
}

/// The plant: state, inputs held over each sample, RK4 at 1 ms.
#[derive(Clone, Debug)]
pub struct TiltPlant {
    af: TiltAirframe,
    state: TiltState,
    inputs: TiltInputs,
    time_s: f64,
    /// A ground at NED down = 0 (off for document 001's free flights).
    ground: bool,
    on_ground: bool,
}

const STEP_S: f64 = 0.001;

impl TiltPlant {
    /// Starts with the commands equal to the state's rotor speeds and tilts.
    pub fn new(af: TiltAirframe, state: TiltState) -> Self {
        let inputs = TiltInputs {
            rotor_speed_cmd_rad_s: state.rotor_speed_rad_s,
            tilt_cmd_rad: state.tilt_rad,
            ..Default::default()
        };
        Self { af, state, inputs, time_s: 0.0, ground: false, on_ground: false }
    }

    /// With a ground at NED down = 0 that the vehicle rests on, as the
    /// "+" quad's plant has: it stops a fall and levels the body, keeping
    /// the heading.
    pub fn with_ground(mut self) -> Self {
        self.ground = true;
        self.on_ground = self.state.position_ned_m[2] >= 0.0;
        self
    }

    /// With the body's yaw rate held at zero, as document 001 flies its
    /// four-state LQRs (model.md, document 001 item 5): a constraint that
    /// takes whatever yaw moment the rotors make.
    pub fn with_yaw_rate_held(mut self) -> Self {
        self.inputs.yaw_rate_held = true;
        self.state.rate_frd_rad_s[2] = 0.0;
        self
    }

    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    pub fn airframe(&self) -> &TiltAirframe {
        &self.af
    }

    pub fn state(&self) -> &TiltState {
        &self.state
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Commands for the next sample (clamped to the actuators' ranges).
    pub fn command(&mut self, rotor_speed_rad_s: [f64; 4], tilt_rad: [f64; 4]) {
        self.inputs.rotor_speed_cmd_rad_s = rotor_speed_rad_s;
        self.inputs.tilt_cmd_rad = tilt_rad;
        if self.af.motor_time_constant_s <= 0.0 {
            let limit = self.af.rotor_speed_max_rad_s;
            self.state.rotor_speed_rad_s = rotor_speed_rad_s.map(|w| w.clamp(-limit, limit));
        }
        if self.af.servo_time_constant_s <= 0.0 {
            let limit = self.af.tilt_max_rad;
            self.state.tilt_rad = tilt_rad.map(|a| a.clamp(-limit, limit));
        }
    }

    /// What an accelerometer at the centre of gravity reads: the
    /// non-gravitational acceleration in FRD.
    pub fn specific_force_frd_m_s2(&self) -> Vec3<f64> {
        if self.on_ground {
            // The ground carries whatever the rotors do not.
            return self.state.attitude.rotate_inv([0.0, 0.0, -self.af.gravity_m_s2]);
        }
        let d = derivative(&self.af, &self.state, &self.inputs);
        let mut a = d.velocity_ned_m_s;
        a[2] -= self.af.gravity_m_s2;
        self.state.attitude.rotate_inv(a)
    }

    /// A constant push from the world (wind, a hand).
    pub fn set_disturbance(&mut self, force_ned_n: Vec3<f64>, torque_frd_n_m: Vec3<f64>) {
        self.inputs.force_ned_n = force_ned_n;
        self.inputs.torque_frd_n_m = torque_frd_n_m;
    }

    pub fn run_for(&mut self, seconds: f64) {
        let steps = libm::round(seconds / STEP_S) as u64;
        for _ in 0..steps {
            let mut next = rk4_step(&self.af, &self.state, &self.inputs, STEP_S);
            self.on_ground = self.ground
                && super::ground_contact(
                    &mut next.position_ned_m,
                    &mut next.velocity_ned_m_s,
                    &mut next.rate_frd_rad_s,
                    &mut next.attitude,
                );
            self.state = next;
            self.time_s += STEP_S;
        }
    }

    /// One control sample.
    pub fn run_sample(&mut self) {
        self.run_for(self.af.sample_time_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_2_ratios_hold_for_the_assumed_airframe() {
        let af = TiltAirframe::quad_tilt();
        assert!((af.mass_kg * af.gravity_m_s2 / af.thrust_coeff - 1.583e5).abs() < 0.001e5);
        assert!((af.drag_coeff / (af.arm_length_m * af.thrust_coeff) - 0.1688).abs() < 1e-4);
        assert!((af.hover_rotor_speed_rad_s() - 198.9).abs() < 0.05, "Table 2 hover row: 198.9 rad/s");
        assert!(TILT_FIELDS.iter().all(|f| (f.get)(&af).is_finite()));
    }

    #[test]
    fn the_wrench_is_the_documents_corrected_equations_in_its_own_frame() {
        let af = TiltAirframe::quad_tilt();
        let w = [230.0, -180.0, 210.0, -250.0];
        let a = [0.3_f64, -0.2, -0.5, 0.1];
        let rate = [0.4, -0.7, 1.1];
        let (f, m) = af.rotor_wrench_zup(&w, &a, rate);
        let (s, c) = (a.map(f64::sin), a.map(f64::cos));
        let ww = w.map(|x| x * x);
        let (kp, l, b, jm) = (af.thrust_coeff, af.arm_length_m, af.drag_coeff, af.rotor_inertia_kg_m2);
        // Eq 3.
        let f_doc = [
            kp * (s[0] * ww[0] - s[2] * ww[2]),
            kp * (s[1] * ww[1] - s[3] * ww[3]),
            kp * (0..4).map(|i| c[i] * ww[i]).sum::<f64>(),
        ];
        // Eq 7 + eq 12 (general sign form) + the gyroscopic moment with the physical sign.
        let h = [
            jm * (w[0] * s[0] - w[2] * s[2]),
            jm * (w[1] * s[1] - w[3] * s[3]),
            jm * (0..4).map(|i| w[i] * c[i]).sum::<f64>(),
        ];
        let [p, q, r] = rate;
        let m_doc = [
            l * kp * (c[1] * ww[1] - c[3] * ww[3]) + b * (-ww[0] * s[0] + ww[2] * s[2]) - (q * h[2] - r * h[1]),
            l * kp * (-c[0] * ww[0] + c[2] * ww[2]) + b * (ww[1] * s[1] - ww[3] * s[3]) - (r * h[0] - p * h[2]),
            b * (-ww[0] * c[0] + ww[1] * c[1] - ww[2] * c[2] + ww[3] * c[3]) - (p * h[1] - q * h[0]),
        ];
        for i in 0..3 {
            assert!((f[i] - f_doc[i]).abs() < 1e-12, "force {i}: {f:?} vs {f_doc:?}");
            assert!((m[i] - m_doc[i]).abs() < 1e-12, "moment {i}: {m:?} vs {m_doc:?}");
        }
    }

    #[test]
    fn tilting_rotor_1_forward_pushes_the_vehicle_forward() {
        // Rotor 1 (front) tilted by +alpha leans its thrust toward +x: the
        // vehicle accelerates forward (north, level and heading north).
        let af = TiltAirframe::quad_tilt();
        let w = af.hover_rotor_speed_rad_s();
        let mut s = TiltState::hovering([w, -w, w, -w]);
        s.tilt_rad[0] = 0.2;
        let d = derivative(&af, &s, &TiltInputs::default());
        assert!(d.velocity_ned_m_s[0] > 0.1, "{:?}", d.velocity_ned_m_s);
        // More thrust on the left rotor (2) rolls the vehicle right (FRD roll > 0).
        let mut s = TiltState::hovering([w, -w * 1.05, w, -w]);
        s.rotor_speed_rad_s[1] = -w * 1.05;
        let d = derivative(&af, &s, &TiltInputs::default());
        assert!(d.rate_frd_rad_s[0] > 0.0, "left rotor faster must roll right: {:?}", d.rate_frd_rad_s);
        // More thrust on the rear rotor (3) lifts the tail: nose down, FRD pitch rate < 0.
        let s = TiltState::hovering([w, -w, w * 1.05, -w]);
        let d = derivative(&af, &s, &TiltInputs::default());
        assert!(d.rate_frd_rad_s[1] < 0.0, "rear rotor faster must pitch nose down: {:?}", d.rate_frd_rad_s);
    }

    #[test]
    fn hover_holds_and_servos_follow_at_their_rate_limit() {
        let af = TiltAirframe::quad_tilt();
        let w = af.hover_rotor_speed_rad_s();
        let mut plant = TiltPlant::new(af, TiltState::hovering([w, -w, w, -w]));
        plant.run_for(2.0);
        let s = plant.state();
        assert!(s.velocity_ned_m_s.iter().all(|v| v.abs() < 1e-9) && s.rate_frd_rad_s.iter().all(|v| v.abs() < 1e-9));
        // A 0.5 rad step on every servo: rate-limited, so 0.1 s gets at most rate * 0.1.
        let mut plant = TiltPlant::new(af, TiltState::hovering([w, -w, w, -w]));
        plant.command([w, -w, w, -w], [0.5, -0.5, 0.5, -0.5]);
        plant.run_for(0.02);
        let t = plant.state().tilt_rad[0];
        assert!(t <= af.servo_rate_max_rad_s * 0.02 + 1e-9 && t > 0.5 * af.servo_rate_max_rad_s * 0.02, "{t}");
        plant.run_for(1.0);
        assert!((plant.state().tilt_rad[0] - 0.5).abs() < 1e-3);
        // Commands beyond the limits are clamped.
        plant.command([900.0, -w, w, -w], [2.0, 0.0, 0.0, 0.0]);
        plant.run_for(1.0);
        assert_eq!(plant.state().rotor_speed_rad_s[0], af.rotor_speed_max_rad_s);
        assert!((plant.state().tilt_rad[0] - af.tilt_max_rad).abs() < 1e-3);
    }

    #[test]
    fn without_input_angular_momentum_is_conserved() {
        // Rotors stopped: the free rigid body with drag only on translation.
        let mut af = TiltAirframe::quad_tilt();
        af.gravity_m_s2 = 0.0;
        let mut s = TiltState::hovering([0.0; 4]);
        s.rate_frd_rad_s = [1.0, -2.0, 0.5];
        let l0 = |s: &TiltState| {
            let j = af.inertia_kg_m2;
            s.attitude.rotate([j[0] * s.rate_frd_rad_s[0], j[1] * s.rate_frd_rad_s[1], j[2] * s.rate_frd_rad_s[2]])
        };
        let before = l0(&s);
        let mut plant = TiltPlant::new(af, s);
        plant.run_for(3.0);
        let after = l0(plant.state());
        for i in 0..3 {
            assert!((after[i] - before[i]).abs() < 1e-9, "{before:?} -> {after:?}");
        }
    }

    #[test]
    fn the_ground_carries_a_stopped_vehicle_and_lets_a_lifting_one_go() {
        let af = TiltAirframe::quad_tilt();
        let mut rest = TiltState::hovering([0.0; 4]);
        rest.position_ned_m = [0.0; 3];
        let mut plant = TiltPlant::new(af, rest).with_ground();
        plant.run_for(1.0);
        assert!(plant.on_ground() && plant.state().position_ned_m[2] == 0.0);
        // At rest the accelerometer reads the ground's push: up, -g in FRD z.
        assert!((plant.specific_force_frd_m_s2()[2] + af.gravity_m_s2).abs() < 1e-9);
        // Above hover speed it climbs (NED down decreases).
        let w = 1.1 * af.hover_rotor_speed_rad_s();
        plant.command([w, -w, w, -w], [0.0; 4]);
        plant.run_for(1.0);
        assert!(!plant.on_ground() && plant.state().position_ned_m[2] < -0.05, "{:?}", plant.state().position_ned_m);
        // Without the ground (document 001's flights) a stopped vehicle falls.
        let mut free = TiltPlant::new(af, rest);
        free.run_for(0.5);
        assert!(free.state().position_ned_m[2] > 1.0);
    }
}

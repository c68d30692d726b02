//! Attitude estimation from gyro and accelerometer: a Mahony complementary
//! filter with gyro bias estimation, after an initial alignment.
//!
//! Alignment averages the first second of readings while the vehicle is
//! still: the accelerometer gives roll and pitch, the gyro its bias, yaw
//! starts at zero (there is no magnetometer). It restarts if the vehicle
//! moves during it.

use common::frame::{Euler, Quat, Vec3, cross, norm, scale};

/// Samples averaged for the initial alignment.
pub const ALIGN_SAMPLES: u32 = 100;

/// The attitude estimate the controllers use.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeEstimate {
    /// `q_ned_frd`.
    pub attitude: Quat<f32>,
    pub euler: Euler<f32>,
    /// Gyro minus estimated bias.
    pub rate_frd_rad_s: Vec3<f32>,
    pub gyro_bias_frd_rad_s: Vec3<f32>,
}

/// Mahony filter state.
#[derive(Clone, Debug)]
pub struct Mahony {
    kp: f32,
    kp_ground: f32,
    ki: f32,
    q: Quat<f32>,
    bias: Vec3<f32>,
    aligned: bool,
    align_n: u32,
    align_accel: Vec3<f32>,
    align_gyro: Vec3<f32>,
    estimate: AttitudeEstimate,
}

impl Mahony {
    /// `kp` in flight, `kp_ground` at rest; bias is estimated at rest only.
    pub fn new(kp: f32, kp_ground: f32, ki: f32) -> Self {
        Self {
            kp,
            kp_ground,
            ki,
            q: Quat::identity(),
            bias: [0.0; 3],
            aligned: false,
            align_n: 0,
            align_accel: [0.0; 3],
            align_gyro: [0.0; 3],
            estimate: AttitudeEstimate::default(),
        }
    }

    pub fn set_gains(&mut self, kp: f32, kp_ground: f32, ki: f32) {
        self.kp = kp;
        self.kp_ground = kp_ground;
        self.ki = ki;
    }

    pub fn aligned(&self) -> bool {
        self.aligned
    }

    pub fn estimate(&self) -> &AttitudeEstimate {
        &self.estimate
    }

    /// Take an alignment from elsewhere (a vehicle already flying).
    pub fn align_to(&mut self, attitude: Euler<f32>, gyro_bias: Vec3<f32>) {
        self.q = Quat::from_euler(attitude);
        self.bias = gyro_bias;
        self.aligned = true;
        self.publish(gyro_bias);
    }

    /// Start over (for example after a sensor fault).
    pub fn reset(&mut self) {
        *self = Self::new(self.kp, self.kp_ground, self.ki);
    }

    /// One sample of gyro [rad/s] and specific force [m/s^2], `dt` apart.
    /// In flight (`flying`) the accelerometer also measures accelerations
    /// that the attitude does not explain (a tilted vehicle speeds up until
    /// drag balances it), so it corrects slowly and the bias is held.
    pub fn update(&mut self, gyro: Vec3<f32>, accel: Vec3<f32>, dt: f32, flying: bool) -> &AttitudeEstimate {
        if !self.aligned {
            self.align(gyro, accel);
            self.publish(gyro);
            return &self.estimate;
        }
        let mut w = [gyro[0] - self.bias[0], gyro[1] - self.bias[1], gyro[2] - self.bias[2]];
        let a_norm = norm(accel);
        // Trust the accelerometer only near 1 g: otherwise it measures manoeuvres.
        if a_norm > 4.0 && a_norm < 16.0 {
            let a = scale(accel, -1.0 / a_norm); // measured "down" (gravity direction) in FRD
            let down = self.q.rotate_inv([0.0, 0.0, 1.0]); // estimated gravity direction in FRD
            let e = cross(a, down);
            let (kp, ki) = if flying { (self.kp, 0.0) } else { (self.kp_ground, self.ki) };
            for i in 0..3 {
                self.bias[i] -= ki * e[i] * dt;
                w[i] += kp * e[i];
            }
        }
        let d = self.q.derivative(w);
        let q = self.q.to_array();
        self.q =
            Quat::from_array([q[0] + d[0] * dt, q[1] + d[1] * dt, q[2] + d[2] * dt, q[3] + d[3] * dt]).normalized();
        self.publish(gyro);
        &self.estimate
    }

    fn publish(&mut self, gyro: Vec3<f32>) {
        self.estimate = AttitudeEstimate {
            attitude: self.q,
            euler: self.q.to_euler(),
            rate_frd_rad_s: [gyro[0] - self.bias[0], gyro[1] - self.bias[1], gyro[2] - self.bias[2]],
            gyro_bias_frd_rad_s: self.bias,
        };
    }

    fn align(&mut self, gyro: Vec3<f32>, accel: Vec3<f32>) {
        let a_norm = norm(accel);
        let still = (a_norm - 9.81).abs() < 1.0 && norm(gyro) < 0.2;
        if !still {
            self.align_n = 0;
            self.align_accel = [0.0; 3];
            self.align_gyro = [0.0; 3];
            return;
        }
        for i in 0..3 {
            self.align_accel[i] += accel[i];
            self.align_gyro[i] += gyro[i];
        }
        self.align_n += 1;
        if self.align_n >= ALIGN_SAMPLES {
            let n = self.align_n as f32;
            let a = scale(self.align_accel, 1.0 / n);
            self.bias = scale(self.align_gyro, 1.0 / n);
            // At rest a = R^T (0, 0, -g): roll = atan2(-ay, -az), pitch = atan2(ax, sqrt(ay^2 + az^2)).
            let roll = libm::atan2f(-a[1], -a[2]);
            let pitch = libm::atan2f(a[0], libm::sqrtf(a[1] * a[1] + a[2] * a[2]));
            self.q = Quat::from_euler(Euler { roll_rad: roll, pitch_rad: pitch, yaw_rad: 0.0 });
            self.aligned = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at_rest(e: Euler<f32>) -> Vec3<f32> {
        Quat::from_euler(e).rotate_inv([0.0, 0.0, -9.81])
    }

    #[test]
    fn alignment_finds_roll_pitch_and_gyro_bias() {
        let truth = Euler { roll_rad: 0.1, pitch_rad: -0.05, yaw_rad: 0.0 };
        let bias = [0.01, -0.02, 0.005];
        let mut m = Mahony::new(0.05, 1.0, 0.05);
        for _ in 0..ALIGN_SAMPLES {
            assert!(!m.aligned());
            m.update(bias, at_rest(truth), 0.01, false);
        }
        assert!(m.aligned());
        let e = m.estimate().euler;
        assert!((e.roll_rad - 0.1).abs() < 1e-4 && (e.pitch_rad + 0.05).abs() < 1e-4, "{e:?}");
        assert!(m.estimate().rate_frd_rad_s.iter().all(|w| w.abs() < 1e-6));
    }

    #[test]
    fn a_wrong_attitude_converges_to_the_accelerometer() {
        let mut m = Mahony::new(0.05, 1.0, 0.05);
        for _ in 0..ALIGN_SAMPLES {
            m.update([0.0; 3], at_rest(Euler::default()), 0.01, false);
        }
        // The vehicle is now held at 20 deg of roll without rotating.
        let tilted = Euler { roll_rad: 0.35, pitch_rad: 0.0, yaw_rad: 0.0 };
        // Bias estimation first absorbs part of the error, then gives it back.
        for _ in 0..4000 {
            m.update([0.0; 3], at_rest(tilted), 0.01, false);
        }
        assert!((m.estimate().euler.roll_rad - 0.35).abs() < 0.005, "{:?}", m.estimate().euler);
    }

    #[test]
    fn gyro_bias_drift_is_estimated_after_alignment() {
        let mut m = Mahony::new(0.05, 1.0, 0.1);
        for _ in 0..ALIGN_SAMPLES {
            m.update([0.0; 3], at_rest(Euler::default()), 0.01, false);
        }
        let drift = [0.02, -0.01, 0.0];
        for _ in 0..6000 {
            m.update(drift, at_rest(Euler::default()), 0.01, false);
        }
        let b = m.estimate().gyro_bias_frd_rad_s;
        assert!((b[0] - 0.02).abs() < 2e-3 && (b[1] + 0.01).abs() < 2e-3, "{b:?}");
        assert!(m.estimate().euler.roll_rad.abs() < 0.01);
    }

    #[test]
    fn in_flight_the_accelerometer_barely_pulls_a_tilted_estimate() {
        let mut m = Mahony::new(0.05, 2.0, 0.05);
        let tilted = Euler { roll_rad: 0.17, pitch_rad: 0.0, yaw_rad: 0.0 };
        m.align_to(tilted, [0.0; 3]);
        // A tilted vehicle accelerating sideways: the accelerometer reads thrust along body z only.
        for _ in 0..100 {
            m.update([0.0; 3], [0.0, 0.0, -9.9], 0.01, true);
        }
        let roll = m.estimate().euler.roll_rad;
        assert!(roll > 0.16, "one second of manoeuvre moves the estimate by < 0.6 deg: {roll}");
        assert_eq!(m.estimate().gyro_bias_frd_rad_s, [0.0; 3], "no bias learning in flight");
    }

    #[test]
    fn motion_during_alignment_restarts_it() {
        let mut m = Mahony::new(0.05, 1.0, 0.05);
        for k in 0..ALIGN_SAMPLES * 2 {
            let gyro = if k == ALIGN_SAMPLES - 10 { [1.0, 0.0, 0.0] } else { [0.0; 3] };
            m.update(gyro, at_rest(Euler::default()), 0.01, false);
            if k == ALIGN_SAMPLES {
                assert!(!m.aligned());
            }
        }
        assert!(m.aligned());
    }
}

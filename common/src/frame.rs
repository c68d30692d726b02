//! Reference frames, attitude and the one conversion from the documents' frame.
//!
//! Inside Vetor every vector is in one of two frames, named in its identifier:
//! - `_frd`: body frame, x forward (toward rotor 1), y right, z down;
//! - `_ned`: world frame, x north, y east, z down (gravity is `+g` along z).
//!
//! This is the convention of MAVLink (ATTITUDE, SET_ATTITUDE_TARGET) and PX4,
//! so telemetry needs no conversion. In it a positive roll lowers the right
//! side, a positive pitch lifts the nose and a positive yaw turns the nose
//! right (clockwise seen from above). Euler angles are Z-Y-X (yaw, pitch, roll):
//! `R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll)`.
//!
//! The source documents use a z-up frame (x toward rotor 1, y toward rotor 4,
//! z up). [`frd_from_zup`] is the only place where their vectors are converted.

use crate::real::Real;

/// A 3-vector.
pub type Vec3<T> = [T; 3];

#[inline]
pub fn add<T: Real>(a: Vec3<T>, b: Vec3<T>) -> Vec3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
pub fn sub<T: Real>(a: Vec3<T>, b: Vec3<T>) -> Vec3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub fn scale<T: Real>(a: Vec3<T>, k: T) -> Vec3<T> {
    [a[0] * k, a[1] * k, a[2] * k]
}

#[inline]
pub fn dot<T: Real>(a: Vec3<T>, b: Vec3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub fn cross<T: Real>(a: Vec3<T>, b: Vec3<T>) -> Vec3<T> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline]
pub fn norm<T: Real>(a: Vec3<T>) -> T {
    dot(a, a).sqrt()
}

/// Convert a vector from the documents' z-up body or world frame
/// (x forward, y left, z up) to FRD or NED. The map is its own inverse.
#[inline]
pub fn frd_from_zup<T: Real>(v: Vec3<T>) -> Vec3<T> {
    [v[0], -v[1], -v[2]]
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_pi<T: Real>(a: T) -> T {
    let pi = T::from_f64(core::f64::consts::PI);
    let two_pi = pi + pi;
    let mut x = a;
    if !x.is_finite() {
        return x;
    }
    while x > pi {
        x -= two_pi;
    }
    while x <= -pi {
        x += two_pi;
    }
    x
}

/// Roll, pitch, yaw in radians (Z-Y-X Euler angles of `R_ned_frd`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Euler<T> {
    pub roll_rad: T,
    pub pitch_rad: T,
    pub yaw_rad: T,
}

/// A unit quaternion; as attitude, `q_ned_frd` rotates FRD vectors into NED.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat<T> {
    pub w: T,
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> Default for Quat<T> {
    fn default() -> Self {
        Self { w: T::ONE, x: T::ZERO, y: T::ZERO, z: T::ZERO }
    }
}

impl<T: Real> Quat<T> {
    pub fn identity() -> Self {
        Self::default()
    }

    pub fn from_euler(e: Euler<T>) -> Self {
        let half = T::from_f64(0.5);
        let (sr, cr) = ((e.roll_rad * half).sin(), (e.roll_rad * half).cos());
        let (sp, cp) = ((e.pitch_rad * half).sin(), (e.pitch_rad * half).cos());
        let (sy, cy) = ((e.yaw_rad * half).sin(), (e.yaw_rad * half).cos());
        Self {
            w: cr * cp * cy + sr * sp * sy,
            x: sr * cp * cy - cr * sp * sy,
            y: cr * sp * cy + sr * cp * sy,
            z: cr * cp * sy - sr * sp * cy,
        }
    }

    pub fn to_euler(&self) -> Euler<T> {
        let two = T::from_f64(2.0);
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let sinp = (two * (w * y - z * x)).clamp(-T::ONE, T::ONE);
        Euler {
            roll_rad: (two * (w * x + y * z)).atan2(T::ONE - two * (x * x + y * y)),
            pitch_rad: sinp.asin(),
            yaw_rad: (two * (w * z + x * y)).atan2(T::ONE - two * (y * y + z * z)),
        }
    }

    pub fn from_array(q: [T; 4]) -> Self {
        Self { w: q[0], x: q[1], y: q[2], z: q[3] }
    }

    pub fn to_array(&self) -> [T; 4] {
        [self.w, self.x, self.y, self.z]
    }

    pub fn conj(&self) -> Self {
        Self { w: self.w, x: -self.x, y: -self.y, z: -self.z }
    }

    pub fn norm(&self) -> T {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }

    pub fn normalized(&self) -> Self {
        let n = self.norm();
        if n == T::ZERO || !n.is_finite() {
            return Self::identity();
        }
        Self { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
    }

    /// Hamilton product `self * o`.
    pub fn mul(&self, o: &Self) -> Self {
        Self {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }

    /// Rotate `v` by this quaternion (FRD -> NED for an attitude).
    pub fn rotate(&self, v: Vec3<T>) -> Vec3<T> {
        let two = T::from_f64(2.0);
        let u = [self.x, self.y, self.z];
        let t = scale(cross(u, v), two);
        add(add(v, scale(t, self.w)), cross(u, t))
    }

    /// Rotate `v` by the inverse (NED -> FRD for an attitude).
    pub fn rotate_inv(&self, v: Vec3<T>) -> Vec3<T> {
        self.conj().rotate(v)
    }

    /// Time derivative for a body angular rate: `qdot = q * (0, w) / 2`.
    pub fn derivative(&self, rate_frd_rad_s: Vec3<T>) -> [T; 4] {
        let half = T::from_f64(0.5);
        let d = self.mul(&Self { w: T::ZERO, x: rate_frd_rad_s[0], y: rate_frd_rad_s[1], z: rate_frd_rad_s[2] });
        [d.w * half, d.x * half, d.y * half, d.z * half]
    }

    /// The rotation vector (axis times angle) of this quaternion, shortest way.
    pub fn to_rotation_vector(&self) -> Vec3<T> {
        let q = if self.w < T::ZERO { Self { w: -self.w, x: -self.x, y: -self.y, z: -self.z } } else { *self };
        let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
        if s < T::from_f64(1e-9) {
            return scale([q.x, q.y, q.z], T::from_f64(2.0));
        }
        let angle = T::from_f64(2.0) * s.atan2(q.w);
        scale([q.x, q.y, q.z], angle / s)
    }
}

/// Euler angle rates from body rates (exact, singular at pitch = +-90 deg).
pub fn euler_rates<T: Real>(e: Euler<T>, rate_frd_rad_s: Vec3<T>) -> Vec3<T> {
    let [p, q, r] = rate_frd_rad_s;
    let (sr, cr) = (e.roll_rad.sin(), e.roll_rad.cos());
    let (sp, cp) = (e.pitch_rad.sin(), e.pitch_rad.cos());
    let tp = sp / cp;
    [p + (q * sr + r * cr) * tp, q * cr - r * sr, (q * sr + r * cr) / cp]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(r: f64, p: f64, y: f64) -> Euler<f64> {
        Euler { roll_rad: r, pitch_rad: p, yaw_rad: y }
    }

    #[test]
    fn euler_to_quaternion_round_trips() {
        for &(r, p, y) in &[(0.1, -0.4, 2.9), (-1.2, 1.3, -0.2), (3.0, 0.0, -3.0), (0.0, 0.0, 0.0)] {
            let back = Quat::from_euler(e(r, p, y)).to_euler();
            assert!((back.roll_rad - r).abs() < 1e-12, "{r} {p} {y} -> {back:?}");
            assert!((back.pitch_rad - p).abs() < 1e-12);
            assert!((back.yaw_rad - y).abs() < 1e-12);
        }
    }

    #[test]
    fn positive_pitch_lifts_the_nose_in_ned() {
        let q = Quat::from_euler(e(0.0, 0.3, 0.0));
        let nose_ned = q.rotate([1.0, 0.0, 0.0]);
        assert!(nose_ned[2] < 0.0, "nose must point up (negative down): {nose_ned:?}");
    }

    #[test]
    fn positive_roll_lowers_the_right_side() {
        let q = Quat::from_euler(e(0.3, 0.0, 0.0));
        let right_ned = q.rotate([0.0, 1.0, 0.0]);
        assert!(right_ned[2] > 0.0, "right wing must point down: {right_ned:?}");
    }

    #[test]
    fn positive_yaw_turns_the_nose_east() {
        let q = Quat::from_euler(e(0.0, 0.0, 0.3));
        assert!(q.rotate([1.0, 0.0, 0.0])[1] > 0.0);
    }

    #[test]
    fn documents_frame_maps_up_to_minus_down() {
        assert_eq!(frd_from_zup([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0]);
        assert_eq!(frd_from_zup(frd_from_zup([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn rotation_vector_of_a_small_roll_is_the_roll() {
        let rv = Quat::from_euler(e(0.2, 0.0, 0.0)).to_rotation_vector();
        assert!((rv[0] - 0.2).abs() < 1e-12 && rv[1].abs() < 1e-12);
    }
}

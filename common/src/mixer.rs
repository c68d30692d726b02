//! Control allocation for a four-rotor vehicle: collective thrust and the
//! per-axis control inputs to per-rotor thrust, with saturation priority.
//!
//! Control inputs are those of document 000 (eq. 3.17) rewritten in FRD:
//! `u = [T, U_roll, U_pitch, U_yaw]` with body torque
//! `tau_frd = [l U_roll, l U_pitch, U_yaw]`, T in N, U_roll and U_pitch in N,
//! U_yaw in N m. For the "+" layout this is model.md correction 7:
//! `U_roll = F4 - F2`, `U_pitch = F1 - F3`, `U_yaw = k (-F1 + F2 - F3 + F4)`.
//!
//! When the rotors cannot deliver everything, roll and pitch are kept first,
//! then yaw, then the collective thrust.

use crate::airframe::RotorDef;
use crate::matrix::Mat;
use crate::real::Real;

/// Which priority levels had to give way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Saturation {
    pub roll_pitch: bool,
    pub yaw: bool,
    pub collective: bool,
}

impl Saturation {
    pub fn any(&self) -> bool {
        self.roll_pitch || self.yaw || self.collective
    }
}

/// Rotor thrusts and what was limited to get them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixOutput<T> {
    pub rotor_thrust_n: [T; 4],
    pub saturation: Saturation,
}

/// The allocation for one rotor layout.
#[derive(Clone, Copy, Debug)]
pub struct Mixer<T> {
    /// Effectiveness: `[T, U_roll, U_pitch, U_yaw] = effectiveness * F`.
    effectiveness: Mat<T, 4, 4>,
    allocation: Mat<T, 4, 4>,
    thrust_min_n: T,
    thrust_max_n: T,
}

impl<T: Real> Mixer<T> {
    /// Build the allocation from geometry; `yaw_per_thrust_m` is k = d/b.
    pub fn new(rotors: &[RotorDef; 4], yaw_per_thrust_m: T, thrust_min_n: T, thrust_max_n: T) -> Self {
        Self::try_new(rotors, yaw_per_thrust_m, thrust_min_n, thrust_max_n)
            .expect("rotor layout must control all four axes")
    }

    /// [`Self::new`], or `None` where the allocation has no inverse (a
    /// yaw per thrust of zero, or one too far from 1 for the arithmetic).
    pub fn try_new(rotors: &[RotorDef; 4], yaw_per_thrust_m: T, thrust_min_n: T, thrust_max_n: T) -> Option<Self> {
        let mut e = Mat::<T, 4, 4>::zeros();
        for (i, r) in rotors.iter().enumerate() {
            // tau = r x (0, 0, -F): tau_x = -r_y F, tau_y = r_x F; drag opposes the spin.
            e[(0, i)] = T::ONE;
            e[(1, i)] = T::from_f64(-r.direction_frd[1]);
            e[(2, i)] = T::from_f64(r.direction_frd[0]);
            e[(3, i)] = -T::from_f64(r.spin.sign_z_frd()) * yaw_per_thrust_m;
        }
        let allocation = e.inverse().ok()?;
        allocation.is_finite().then_some(Self { effectiveness: e, allocation, thrust_min_n, thrust_max_n })
    }

    pub fn thrust_range_n(&self) -> (T, T) {
        (self.thrust_min_n, self.thrust_max_n)
    }

    /// Rotor thrusts to `[T, U_roll, U_pitch, U_yaw]`.
    pub fn unmix(&self, rotor_thrust_n: [T; 4]) -> [T; 4] {
        let f = Mat::<T, 4, 1>::from_fn(|i, _| rotor_thrust_n[i]);
        let u = self.effectiveness * f;
        [u[(0, 0)], u[(1, 0)], u[(2, 0)], u[(3, 0)]]
    }

    /// `[T, U_roll, U_pitch, U_yaw]` to rotor thrusts, without limits.
    pub fn mix_unlimited(&self, u: [T; 4]) -> [T; 4] {
        let mut f = [T::ZERO; 4];
        for i in 0..4 {
            for j in 0..4 {
                f[i] += self.allocation[(i, j)] * u[j];
            }
        }
        f
    }

    /// `[T, U_roll, U_pitch, U_yaw]` to rotor thrusts within limits, giving
    /// up collective first, then yaw, then (scaled) roll and pitch.
    pub fn mix(&self, u: [T; 4]) -> MixOutput<T> {
        let mut sat = Saturation::default();
        let range = self.thrust_max_n - self.thrust_min_n;
        let col = |j: usize| {
            [self.allocation[(0, j)], self.allocation[(1, j)], self.allocation[(2, j)], self.allocation[(3, j)]]
        };
        let (c_t, c_r, c_p, c_y) = (col(0), col(1), col(2), col(3));
        let finite = |v: T| if v.is_finite() { v } else { T::ZERO };
        let (t, ur, up, uy) = (finite(u[0]), finite(u[1]), finite(u[2]), finite(u[3]));
        let mut d = [T::ZERO; 4];
        let mut y = [T::ZERO; 4];
        for i in 0..4 {
            d[i] = c_r[i] * ur + c_p[i] * up;
            y[i] = c_y[i] * uy;
        }
        let spread = |v: &[T; 4]| {
            let (mut lo, mut hi) = (v[0], v[0]);
            for &x in v.iter() {
                lo = lo.min(x);
                hi = hi.max(x);
            }
            (lo, hi)
        };
        // Roll and pitch alone must fit in the thrust range.
        let (lo, hi) = spread(&d);
        if hi - lo > range {
            let k = range / (hi - lo);
            for v in d.iter_mut() {
                *v *= k;
            }
            sat.roll_pitch = true;
        }
        // The largest share of yaw that still fits (the spread is convex in
        // it). All of it fits exactly when the spread with all of it does:
        // that common case needs no divisions.
        let mut alpha = T::ONE;
        let mut full = d;
        for i in 0..4 {
            full[i] += y[i];
        }
        let (full_lo, full_hi) = spread(&full);
        let fits = full_hi - full_lo <= range;
        for i in 0..4 {
            if fits {
                break;
            }
            for j in 0..4 {
                let dy = y[i] - y[j];
                if dy > T::ZERO {
                    let room = range - (d[i] - d[j]);
                    alpha = alpha.min((room / dy).max(T::ZERO));
                }
            }
        }
        if alpha < T::ONE {
            sat.yaw = true;
        }
        for i in 0..4 {
            d[i] += alpha * y[i];
        }
        // Collective last: shift it until every rotor is within range.
        let (lo, hi) = spread(&d);
        let per_rotor = t * c_t[0];
        let mut base = per_rotor;
        let (base_lo, base_hi) = (self.thrust_min_n - lo, self.thrust_max_n - hi);
        if base < base_lo {
            base = base_lo;
        }
        if base > base_hi {
            base = base_hi;
        }
        if base != per_rotor {
            sat.collective = true;
        }
        let mut f = [T::ZERO; 4];
        for i in 0..4 {
            // The collective column of a symmetric layout is 1/4 on every rotor.
            f[i] = (base + d[i]).clamp(self.thrust_min_n, self.thrust_max_n);
        }
        MixOutput { rotor_thrust_n: f, saturation: sat }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::{Airframe, PLUS_ROTORS};

    fn mixer() -> Mixer<f64> {
        let af = Airframe::quad_plus();
        Mixer::new(&PLUS_ROTORS, af.yaw_torque_per_thrust_m(), af.rotor_thrust_min_n, af.rotor_thrust_max_n)
    }

    #[test]
    fn mix_unmix_round_trips() {
        let m = mixer();
        for f in [[3.0, 3.5, 4.0, 2.5], [0.0, 12.0, 6.0, 1.0], [5.0; 4]] {
            let u = m.unmix(f);
            let back = m.mix(u).rotor_thrust_n;
            for i in 0..4 {
                assert!((back[i] - f[i]).abs() < 1e-12, "{f:?} -> {u:?} -> {back:?}");
            }
        }
        let u = [14.0, 0.5, -0.3, 0.05];
        let back = m.unmix(m.mix_unlimited(u));
        for i in 0..4 {
            assert!((back[i] - u[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn allocation_matches_model_md_correction_7() {
        let af = Airframe::quad_plus();
        let k = af.yaw_torque_per_thrust_m();
        let (t, u2, u3, u4) = (14.0, 0.4, 0.3, 0.02);
        // Document (z-up): F1 = U1/4 - U3/2 + U4/(4k), ...; in FRD U_pitch = -U3 and U_yaw = -U4.
        let want = [
            t / 4.0 - u3 / 2.0 + u4 / (4.0 * k),
            t / 4.0 - u2 / 2.0 - u4 / (4.0 * k),
            t / 4.0 + u3 / 2.0 + u4 / (4.0 * k),
            t / 4.0 + u2 / 2.0 - u4 / (4.0 * k),
        ];
        let got = mixer().mix_unlimited([t, u2, -u3, -u4]);
        for i in 0..4 {
            assert!((got[i] - want[i]).abs() < 1e-9, "rotor {}: {} vs {}", i + 1, got[i], want[i]);
        }
    }

    #[test]
    fn yaw_gives_way_before_roll_and_collective_before_yaw() {
        let m = mixer();
        // A yaw demand far beyond the ~0.49 N m authority next to a roll demand.
        let out = m.mix([14.0, 2.0, 0.0, 5.0]);
        assert!(out.saturation.yaw && !out.saturation.roll_pitch);
        let u = m.unmix(out.rotor_thrust_n);
        assert!((u[1] - 2.0).abs() < 1e-9, "roll kept: {u:?}");
        assert!(u[3] > 0.0 && u[3] < 5.0, "yaw reduced but same sign: {u:?}");
        // Near full throttle the collective drops so that roll still fits.
        let out = m.mix([50.0, 4.0, 0.0, 0.0]);
        assert!(out.saturation.collective && !out.saturation.roll_pitch && !out.saturation.yaw);
        let u = m.unmix(out.rotor_thrust_n);
        assert!((u[1] - 4.0).abs() < 1e-9 && u[0] < 50.0);
        for f in out.rotor_thrust_n {
            assert!((0.0..=12.86).contains(&f));
        }
    }

    #[test]
    fn an_impossible_roll_is_scaled_not_reversed() {
        let out = mixer().mix([20.0, 30.0, 0.0, 0.0]);
        assert!(out.saturation.roll_pitch);
        let u = mixer().unmix(out.rotor_thrust_n);
        assert!(u[1] > 12.0, "as much roll as possible, same sign: {u:?}");
    }

    #[test]
    fn non_finite_inputs_give_finite_thrusts() {
        let out = mixer().mix([f64::NAN, f64::INFINITY, 0.0, 0.0]);
        assert!(out.rotor_thrust_n.iter().all(|f| f.is_finite()));
    }
}

//! The Sylvester equation `A X - X B = C` and pole placement by it.
//!
//! The thesis calls its design "Lyapunov": choose `A~` with the wanted
//! closed-loop eigenvalues and `K~` with (A~, K~) observable, solve
//! `A P - P A~ = B K~` and take `K = K~ P^-1`; then `A - B K = P A~ P^-1`
//! has the eigenvalues of `A~`. The same construction places `z` poles on a
//! discrete pair.

use super::DesignError;
use super::ctrb::{is_controllable, is_observable};
use crate::matrix::Mat;
use crate::real::Real;

/// Solve `A X - X B = C` through its Kronecker form
/// `(I (x) A - B^T (x) I) vec X = vec C`; `NM` must be `N * M`. Unique when
/// A and B share no eigenvalue.
pub fn solve_sylvester<T: Real, const N: usize, const M: usize, const NM: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, M, M>,
    c: &Mat<T, N, M>,
) -> Result<Mat<T, N, M>, DesignError> {
    const { assert!(NM == N * M, "NM must equal N * M") };
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return Err(DesignError::InvalidInput("Sylvester matrices must be finite"));
    }
    // Column-major vec: index of X[i][j] is j * N + i.
    let mut k = Mat::<T, NM, NM>::zeros();
    let mut rhs = Mat::<T, NM, 1>::zeros();
    for j in 0..M {
        for i in 0..N {
            let row = j * N + i;
            rhs[(row, 0)] = c[(i, j)];
            for l in 0..N {
                k[(row, j * N + l)] += a[(i, l)];
            }
            for l in 0..M {
                k[(row, l * N + i)] -= b[(l, j)];
            }
        }
    }
    let v = k.solve(&rhs).map_err(|_| DesignError::Singular("Sylvester equation (A and A~ share an eigenvalue)"))?;
    Ok(Mat::from_fn(|i, j| v[(j * N + i, 0)]))
}

/// Solve the continuous Lyapunov equation `A^T P + P A + Q = 0`.
pub fn solve_lyapunov<T: Real, const N: usize, const NN: usize>(
    a: &Mat<T, N, N>,
    q: &Mat<T, N, N>,
) -> Result<Mat<T, N, N>, DesignError> {
    Ok(solve_sylvester::<T, N, N, NN>(&a.transpose(), &(-*a), &(-*q))?.symmetrize())
}

/// Pole placement by the Sylvester equation. `a_tilde` holds the wanted
/// eigenvalues (real or in real 2x2 blocks), `k_tilde` any gain with
/// (A~, K~) observable. `NM` must be `N * M`.
pub fn place_by_sylvester<T: Real, const N: usize, const M: usize, const NM: usize, const NN: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    a_tilde: &Mat<T, N, N>,
    k_tilde: &Mat<T, M, N>,
) -> Result<Mat<T, M, N>, DesignError> {
    const { assert!(NN == N * N, "NN must equal N * N") };
    if !is_controllable::<T, N, M, NM>(a, b) {
        return Err(DesignError::NotControllable);
    }
    if !is_observable::<T, N, M, NM>(a_tilde, k_tilde) {
        return Err(DesignError::NotObservable);
    }
    let p = solve_sylvester::<T, N, N, NN>(a, a_tilde, &(*b * *k_tilde))?;
    let p_inv = p.inverse().map_err(|_| DesignError::Singular("P of the Sylvester design"))?;
    Ok(*k_tilde * p_inv)
}

/// A wanted second-order pole pair `s^2 + 2 zeta omega_n s + omega_n^2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrder<T> {
    pub omega_n_rad_s: T,
    pub zeta: T,
}

impl<T: Real> SecondOrder<T> {
    pub fn validate(&self) -> Result<(), DesignError> {
        if !(self.omega_n_rad_s.is_finite() && self.omega_n_rad_s > T::ZERO) {
            return Err(DesignError::InvalidInput("omega_n must be finite and > 0"));
        }
        if !(self.zeta.is_finite() && self.zeta > T::ZERO) {
            return Err(DesignError::InvalidInput("zeta must be finite and > 0"));
        }
        Ok(())
    }

    /// The two continuous poles.
    pub fn poles(&self) -> [super::Complex<T>; 2] {
        let (w, z) = (self.omega_n_rad_s, self.zeta);
        let disc = z * z - T::ONE;
        if disc >= T::ZERO {
            let s = w * disc.sqrt();
            [super::Complex { re: -z * w + s, im: T::ZERO }, super::Complex { re: -z * w - s, im: T::ZERO }]
        } else {
            let s = w * (-disc).sqrt();
            [super::Complex { re: -z * w, im: s }, super::Complex { re: -z * w, im: -s }]
        }
    }

    /// The poles mapped to `z = exp(s Ts)`.
    pub fn discrete_poles(&self, ts: T) -> [super::Complex<T>; 2] {
        let [a, b] = self.poles();
        [a.exp_scaled(ts), b.exp_scaled(ts)]
    }
}

/// A real matrix with the given pole pair as eigenvalues: a 2x2 real block
/// `[[re, im], [-im, re]]` for a complex pair, diagonal for distinct real
/// poles, a Jordan block for a repeated pole.
pub fn pole_matrix<T: Real>(poles: [super::Complex<T>; 2]) -> Mat<T, 2, 2> {
    let [p1, p2] = poles;
    if p1.im != T::ZERO {
        let im = p1.im.abs();
        Mat::from_rows([[p1.re, im], [-im, p1.re]])
    } else if (p1.re - p2.re).abs() > T::EPSILON * T::from_f64(1e3) * (T::ONE + p1.re.abs()) {
        Mat::diag([p1.re, p2.re])
    } else {
        Mat::from_rows([[p1.re, T::ONE], [T::ZERO, p1.re]])
    }
}

/// Place a pole pair on a single-input second-order pair with the thesis's
/// K~ = [1 1].
pub fn place_second_order<T: Real>(
    a: &Mat<T, 2, 2>,
    b: &Mat<T, 2, 1>,
    poles: [super::Complex<T>; 2],
) -> Result<Mat<T, 1, 2>, DesignError> {
    let k_tilde = Mat::from_rows([[T::ONE, T::ONE]]);
    place_by_sylvester::<T, 2, 1, 2, 4>(a, b, &pole_matrix(poles), &k_tilde)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::eig2;

    #[test]
    fn an_overdamped_or_critical_pair_has_two_real_poles_in_the_left_half_plane() {
        // zeta 1.25, omega_n 10: s = -12.5 +- 7.5.
        let [a, b] = SecondOrder { omega_n_rad_s: 10.0, zeta: 1.25 }.poles();
        assert!((a.re + 5.0).abs() < 1e-12 && (b.re + 20.0).abs() < 1e-12 && a.im == 0.0 && b.im == 0.0, "{a:?} {b:?}");
        // Critical: a double pole at -omega_n.
        let [a, b] = SecondOrder { omega_n_rad_s: 10.0, zeta: 1.0 }.poles();
        assert!((a.re + 10.0).abs() < 1e-12 && (b.re + 10.0).abs() < 1e-12, "{a:?} {b:?}");
    }

    #[test]
    fn sylvester_solution_satisfies_the_equation() {
        let a = Mat::<f64, 3, 3>::from_rows([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0], [1.0, 0.0, 2.0]]);
        let b = Mat::<f64, 2, 2>::from_rows([[-4.0, 1.0], [0.5, -6.0]]);
        let c = Mat::<f64, 3, 2>::from_rows([[1.0, 0.0], [2.0, -1.0], [0.0, 3.0]]);
        let x = solve_sylvester::<f64, 3, 2, 6>(&a, &b, &c).unwrap();
        assert!((a * x - x * b - c).max_abs() < 1e-13);
    }

    #[test]
    fn shared_eigenvalues_are_an_error_not_a_nan() {
        let a = Mat::<f64, 2, 2>::diag([-1.0, -2.0]);
        let e = solve_sylvester::<f64, 2, 2, 4>(&a, &a, &Mat::identity());
        assert!(matches!(e, Err(DesignError::Singular(_))));
        let nan = Mat::<f64, 2, 2>::diag([f64::NAN, -2.0]);
        assert!(matches!(
            solve_sylvester::<f64, 2, 2, 4>(&nan, &a, &Mat::identity()),
            Err(DesignError::InvalidInput(_))
        ));
    }

    #[test]
    fn lyapunov_solution_is_positive_for_a_stable_matrix() {
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [-4.0, -1.0]]);
        let p = solve_lyapunov::<f64, 2, 4>(&a, &Mat::identity()).unwrap();
        assert!((a.transpose() * p + p * a + Mat::identity()).max_abs() < 1e-13);
        assert!(p[(0, 0)] > 0.0 && p.determinant() > 0.0);
    }

    #[test]
    fn closed_loop_eigenvalues_are_the_placed_poles() {
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [0.0, 0.0]]);
        let b = Mat::<f64, 2, 1>::from_rows([[0.0], [16.0]]);
        for (w, z) in [(10.0, 0.8), (5.0, 1.0), (7.0, 1.5), (20.0, 0.3)] {
            let poles = SecondOrder { omega_n_rad_s: w, zeta: z }.poles();
            let k = place_second_order(&a, &b, poles).unwrap();
            let got = eig2(&(a - b * k));
            for (g, p) in got.iter().zip(poles.iter()) {
                assert!(
                    (g.re - p.re).abs() < 1e-6 * w && (g.im.abs() - p.im.abs()).abs() < 1e-6 * w,
                    "{w} {z}: {got:?} vs {poles:?}"
                );
            }
        }
    }

    #[test]
    fn multi_input_placement_places_every_pole() {
        let a = Mat::<f64, 3, 3>::from_rows([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, -2.0, 0.5]]);
        let b = Mat::<f64, 3, 2>::from_rows([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        let at = Mat::<f64, 3, 3>::from_rows([[-1.0, 0.0, 0.0], [0.0, -2.0, 1.0], [0.0, -1.0, -2.0]]);
        let kt = Mat::<f64, 2, 3>::from_rows([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]]);
        let k = place_by_sylvester::<f64, 3, 2, 6, 9>(&a, &b, &at, &kt).unwrap();
        let acl = a - b * k;
        // Same spectrum as A~: equal characteristic polynomial coefficients.
        let char3 = |m: &Mat<f64, 3, 3>| {
            let tr = m.trace();
            let m2 = *m * *m;
            (tr, (tr * tr - m2.trace()) / 2.0, m.determinant())
        };
        let (x, y) = (char3(&acl), char3(&at));
        assert!((x.0 - y.0).abs() < 1e-9 && (x.1 - y.1).abs() < 1e-9 && (x.2 - y.2).abs() < 1e-9, "{x:?} {y:?}");
    }
}

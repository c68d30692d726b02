//! Riccati equations and LQR gains.
//!
//! - [`dare`]: the discrete algebraic Riccati equation
//!   `P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q`, solved by the
//!   structure-preserving doubling algorithm (quadratic convergence);
//! - [`riccati_step`]: one step of the Riccati difference equation, as the
//!   time-varying LQR takes every sample (document 000, eqs. 2.36-2.37);
//! - [`dlqr`]: the steady-state discrete LQR gain, `u = -K x`;
//! - [`lqr`]: the continuous LQR by Newton-Kleinman iteration.

use super::DesignError;
use super::sylvester::solve_lyapunov;
use super::zoh::zoh;
use crate::matrix::Mat;
use crate::real::Real;

/// Iteration limit of the doubling algorithm (it converges in ~10-30).
pub const DARE_MAX_ITERATIONS: u32 = 100;
/// Iteration limit of Newton-Kleinman (it converges in ~5-15).
pub const CARE_MAX_ITERATIONS: u32 = 60;

/// A Riccati solution and its gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lqr<T, const N: usize, const M: usize> {
    pub p: Mat<T, N, N>,
    pub k: Mat<T, M, N>,
    pub iterations: u32,
}

/// Whether a symmetric matrix is positive definite (Cholesky succeeds).
pub fn is_positive_definite<T: Real, const N: usize>(m: &Mat<T, N, N>) -> bool {
    let mut l = Mat::<T, N, N>::zeros();
    for j in 0..N {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > T::ZERO) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..N {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    true
}

fn check_weights<T: Real, const N: usize, const M: usize>(
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
) -> Result<(), DesignError> {
    if !(q.is_finite() && r.is_finite()) {
        return Err(DesignError::InvalidInput("Q and R must be finite"));
    }
    let tol = T::from_f64(1e-9) * (T::ONE + q.max_abs());
    if (*q - q.transpose()).max_abs() > tol || (0..N).any(|i| q[(i, i)] < T::ZERO) {
        return Err(DesignError::InvalidInput("Q must be symmetric positive semidefinite"));
    }
    if !is_positive_definite(r) {
        return Err(DesignError::InvalidInput("R must be symmetric positive definite"));
    }
    Ok(())
}

/// Spectral radius below one, tested by repeated squaring.
pub fn is_schur_stable<T: Real, const N: usize>(m: &Mat<T, N, N>) -> bool {
    let mut p = *m;
    for _ in 0..40 {
        let n = p.norm_inf();
        if !n.is_finite() || n > T::from_f64(1e30) {
            return false;
        }
        if n < T::from_f64(1e-3) {
            return true;
        }
        p = p * p;
    }
    false
}

/// `K = (R + B^T P B)^-1 B^T P A`.
pub fn dlqr_gain<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    r: &Mat<T, M, M>,
    p: &Mat<T, N, N>,
) -> Result<Mat<T, M, N>, DesignError> {
    let bt_p = b.transpose() * *p;
    let s = *r + bt_p * *b;
    s.solve(&(bt_p * *a)).map_err(|_| DesignError::Singular("R + B^T P B"))
}

/// One Riccati step from `p`: returns `(P_next, K)` with
/// `K = (R + B^T P B)^-1 B^T P A` and `P_next = Q + A^T P (A - B K)`,
/// computed as `Q + A^T (P A) - (B^T P A)^T K` (the same for symmetric `P`):
/// the products are shared with the gain, and only the upper triangle of
/// the symmetric result is formed.
pub fn riccati_step<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
    p: &Mat<T, N, N>,
) -> Result<(Mat<T, N, N>, Mat<T, M, N>), DesignError> {
    let pa = *p * *a;
    let bt = b.transpose();
    let bt_pa = bt * pa;
    let s = *r + bt * (*p * *b);
    let k = s.solve(&bt_pa).map_err(|_| DesignError::Singular("R + B^T P B"))?;
    let mut next = *q;
    // Columns are contiguous in nalgebra's column-major storage.
    for j in 0..N {
        let (col, k_col) = (pa.col_slice(j), k.col_slice(j));
        for i in 0..=j {
            let v = q[(i, j)] + T::dot(a.col_slice(i), col) - T::dot(bt_pa.col_slice(i), k_col);
            next[(i, j)] = v;
            next[(j, i)] = v;
        }
    }
    if !next.is_finite() {
        return Err(DesignError::NotStabilisable);
    }
    Ok((next, k))
}

/// Relative residual of the DARE at `p`.
pub fn dare_residual<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
    p: &Mat<T, N, N>,
) -> T {
    match riccati_step(a, b, q, r, p) {
        Ok((next, _)) => (next - *p).norm_fro() / p.norm_fro().max(T::EPSILON),
        Err(_) => T::from_f64(f64::INFINITY),
    }
}

/// Solve the DARE for its stabilising solution.
pub fn dare<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
) -> Result<Lqr<T, N, M>, DesignError> {
    if !(a.is_finite() && b.is_finite()) {
        return Err(DesignError::InvalidInput("A and B must be finite"));
    }
    check_weights(q, r)?;
    let r_inv_bt = r.solve(&b.transpose()).map_err(|_| DesignError::Singular("R"))?;
    let id = Mat::<T, N, N>::identity();
    let (mut ak, mut gk, mut hk) = (*a, (*b * r_inv_bt).symmetrize(), *q);
    let tol = T::EPSILON * T::from_f64(64.0);
    let mut iterations = 0;
    loop {
        iterations += 1;
        let w = (id + gk * hk).lu().map_err(|_| DesignError::NotStabilisable)?;
        let wa = w.solve(&ak);
        let wg = w.solve(&gk);
        let h_next = (hk + ak.transpose() * hk * wa).symmetrize();
        let g_next = (gk + ak * wg * ak.transpose()).symmetrize();
        let a_next = ak * wa;
        if !(h_next.is_finite() && g_next.is_finite() && a_next.is_finite()) || h_next.max_abs() > T::from_f64(1e150) {
            return Err(DesignError::NotStabilisable);
        }
        let change = (h_next - hk).norm_fro();
        hk = h_next;
        gk = g_next;
        ak = a_next;
        if change <= tol * hk.norm_fro().max(T::EPSILON) {
            break;
        }
        if iterations >= DARE_MAX_ITERATIONS {
            return Err(DesignError::NotConverged { iterations });
        }
    }
    let k = dlqr_gain(a, b, r, &hk)?;
    if !is_schur_stable(&(*a - *b * k)) {
        return Err(DesignError::NotStabilisable);
    }
    Ok(Lqr { p: hk, k, iterations })
}

/// Steady-state discrete LQR on `(A, B)` with weights `Q`, `R`.
pub fn dlqr<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
) -> Result<Lqr<T, N, M>, DesignError> {
    dare(a, b, q, r)
}

/// Continuous LQR (`A^T P + P A - P B R^-1 B^T P + Q = 0`, `K = R^-1 B^T P`)
/// by Newton-Kleinman, started from the discrete LQR of a fine ZOH of the
/// plant (which stabilises it). `NN` must be `N * N`.
pub fn lqr<T: Real, const N: usize, const M: usize, const NN: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    q: &Mat<T, N, N>,
    r: &Mat<T, M, M>,
) -> Result<Lqr<T, N, M>, DesignError> {
    check_weights(q, r)?;
    let h = T::from_f64(1e-3) / (T::ONE + a.norm_inf());
    let (ad, bd) = zoh(a, b, h)?;
    let mut k = dlqr(&ad, &bd, &q.scale(h), &r.scale(h))?.k;
    let mut p_prev = Mat::<T, N, N>::zeros();
    for iterations in 1..=CARE_MAX_ITERATIONS {
        let acl = *a - *b * k;
        let qk = *q + k.transpose() * *r * k;
        let p = solve_lyapunov::<T, N, NN>(&acl, &qk)?;
        if !is_positive_definite(&(p + Mat::identity().scale(T::EPSILON * (T::ONE + p.max_abs())))) {
            return Err(DesignError::NotStabilisable);
        }
        k = r.solve(&(b.transpose() * p)).map_err(|_| DesignError::Singular("R"))?;
        if (p - p_prev).norm_fro() <= T::EPSILON * T::from_f64(1e3) * p.norm_fro() {
            return Ok(Lqr { p, k, iterations });
        }
        p_prev = p;
    }
    Err(DesignError::NotConverged { iterations: CARE_MAX_ITERATIONS })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_definiteness_is_told_on_coupled_matrices_too() {
        // Eigenvalues 2.5 +- sqrt(4.25): both positive, though an off-diagonal 2 exceeds the 1.5 below it.
        assert!(is_positive_definite(&Mat::from_rows([[4.0, 2.0], [2.0, 1.5]])));
        // Eigenvalues -1 and 3.
        assert!(!is_positive_definite(&Mat::from_rows([[1.0, 2.0], [2.0, 1.0]])));
        // A 3 x 3 one whose last pivot is 1 only with every earlier column right.
        let m = Mat::from_rows([[4.0, 2.0, 2.0], [2.0, 5.0, 3.0], [2.0, 3.0, 4.0]]);
        assert!(is_positive_definite(&m));
        assert!(!is_positive_definite(&(m - Mat::identity().scale(2.0))));
    }

    fn double_integrator() -> (Mat<f64, 2, 2>, Mat<f64, 2, 1>) {
        zoh(&Mat::from_rows([[0.0, 1.0], [0.0, 0.0]]), &Mat::from_rows([[0.0], [16.6]]), 0.01).unwrap()
    }

    #[test]
    fn dare_solution_satisfies_the_riccati_equation() {
        let (a, b) = double_integrator();
        let q = Mat::diag([0.101, 0.005]);
        let r = Mat::from_rows([[0.0025]]);
        let sol = dare(&a, &b, &q, &r).unwrap();
        assert!(dare_residual(&a, &b, &q, &r, &sol.p) <= 1e-9);
        assert!(is_positive_definite(&sol.p));
        assert!(is_schur_stable(&(a - b * sol.k)));
    }

    #[test]
    fn riccati_iteration_converges_to_the_dare_solution() {
        let (a, b) = double_integrator();
        let q = Mat::diag([0.101, 0.005]);
        let r = Mat::from_rows([[0.0025]]);
        let sol = dare(&a, &b, &q, &r).unwrap();
        let mut p = q;
        let mut k = Mat::zeros();
        for _ in 0..5000 {
            (p, k) = riccati_step(&a, &b, &q, &r, &p).unwrap();
        }
        assert!((p - sol.p).max_abs() / sol.p.max_abs() < 1e-9);
        assert!((k - sol.k).max_abs() / sol.k.max_abs() < 1e-9);
    }

    #[test]
    fn an_unstabilisable_pair_is_an_error_not_a_nan() {
        // An unstable mode (|z| = 1.5) that the input cannot reach.
        let a = Mat::<f64, 2, 2>::diag([1.5, 0.5]);
        let b = Mat::<f64, 2, 1>::from_rows([[0.0], [1.0]]);
        let q = Mat::identity();
        let r = Mat::from_rows([[1.0]]);
        assert_eq!(dare(&a, &b, &q, &r), Err(DesignError::NotStabilisable));
        // Continuous: an unstable uncontrollable mode.
        let ac = Mat::<f64, 2, 2>::diag([1.0, -1.0]);
        assert!(lqr::<f64, 2, 1, 4>(&ac, &b, &q, &r).is_err());
    }

    #[test]
    fn bad_weights_are_refused() {
        let (a, b) = double_integrator();
        let r = Mat::from_rows([[0.0]]);
        assert!(matches!(dare(&a, &b, &Mat::identity(), &r), Err(DesignError::InvalidInput(_))));
        let q = Mat::diag([f64::NAN, 1.0]);
        assert!(matches!(dare(&a, &b, &q, &Mat::identity()), Err(DesignError::InvalidInput(_))));
        // Q fails on either count alone: not symmetric, or a negative weight.
        let refused = |q: Mat<f64, 2, 2>| {
            dare(&a, &b, &q, &Mat::identity())
                == Err(DesignError::InvalidInput("Q must be symmetric positive semidefinite"))
        };
        assert!(refused(Mat::from_rows([[1.0, 0.5], [0.0, 1.0]])));
        assert!(refused(Mat::diag([1.0, -0.1])));
        assert!(!refused(Mat::diag([1.0, 0.0])));
    }

    #[test]
    fn schur_stability_is_the_spectral_radius_below_one() {
        assert!(is_schur_stable(&Mat::<f64, 2, 2>::diag([0.99, -0.5])));
        assert!(!is_schur_stable(&Mat::<f64, 2, 2>::diag([1.01, 0.5])));
        // A rotation by 0.1 rad scaled by 0.95: complex poles of modulus 0.95; by 1.05: outside.
        let rot =
            |r: f64| Mat::from_rows([[r * 0.1f64.cos(), -r * 0.1f64.sin()], [r * 0.1f64.sin(), r * 0.1f64.cos()]]);
        assert!(is_schur_stable(&rot(0.95)));
        assert!(!is_schur_stable(&rot(1.05)));
    }

    #[test]
    fn the_doubling_converges_in_a_few_iterations() {
        // Quadratic convergence: the thesis's roll DLQR in a handful of doublings, counted.
        let (a, b) = double_integrator();
        let sol = dare(&a, &b, &Mat::diag([0.101, 0.005]), &Mat::from_rows([[0.0025]])).unwrap();
        assert!((3..=20).contains(&sol.iterations), "{} iterations", sol.iterations);
    }

    #[test]
    fn continuous_lqr_matches_the_closed_form_for_a_double_integrator() {
        // For xdd = b u, Q = diag(q1, q2), R = r: K = [sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r)/b)].
        let (bb, q1, q2, r) = (16.6, 0.101, 0.005, 0.0025);
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [0.0, 0.0]]);
        let b = Mat::<f64, 2, 1>::from_rows([[0.0], [bb]]);
        let sol = lqr::<f64, 2, 1, 4>(&a, &b, &Mat::diag([q1, q2]), &Mat::from_rows([[r]])).unwrap();
        let k1 = (q1 / r).sqrt();
        let k2 = (q2 / r + 2.0 * k1 / bb).sqrt();
        assert!((sol.k[(0, 0)] - k1).abs() < 1e-9 * k1, "{:?}", sol.k);
        assert!((sol.k[(0, 1)] - k2).abs() < 1e-9 * k2, "{:?}", sol.k);
    }
}

//! Controllability and observability (Kalman rank tests).

use crate::matrix::Mat;
use crate::real::Real;

/// `[B, AB, ..., A^(N-1) B]`; `NM` must be `N * M`.
pub fn controllability_matrix<T: Real, const N: usize, const M: usize, const NM: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
) -> Mat<T, N, NM> {
    const { assert!(NM == N * M, "NM must equal N * M") };
    let mut out = Mat::<T, N, NM>::zeros();
    let mut akb = *b;
    for k in 0..N {
        out.set_block(0, k * M, &akb);
        akb = *a * akb;
    }
    out
}

/// `[C; CA; ...; C A^(N-1)]`; `PN` must be `P * N`.
pub fn observability_matrix<T: Real, const N: usize, const P: usize, const PN: usize>(
    a: &Mat<T, N, N>,
    c: &Mat<T, P, N>,
) -> Mat<T, PN, N> {
    controllability_matrix::<T, N, P, PN>(&a.transpose(), &c.transpose()).transpose()
}

/// Relative tolerance of the rank tests.
pub fn rank_tolerance<T: Real>() -> T {
    T::EPSILON * T::from_f64(1e4)
}

pub fn is_controllable<T: Real, const N: usize, const M: usize, const NM: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
) -> bool {
    controllability_matrix::<T, N, M, NM>(a, b).rank(rank_tolerance()) == N
}

pub fn is_observable<T: Real, const N: usize, const P: usize, const PN: usize>(
    a: &Mat<T, N, N>,
    c: &Mat<T, P, N>,
) -> bool {
    observability_matrix::<T, N, P, PN>(a, c).rank(rank_tolerance()) == N
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_eq_3_48_controllability_of_the_roll_axis() {
        let b1 = 0.29 / 0.0174775;
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [0.0, 0.0]]);
        let b = Mat::<f64, 2, 1>::from_rows([[0.0], [b1]]);
        let c = controllability_matrix::<f64, 2, 1, 2>(&a, &b);
        assert_eq!(c, Mat::from_rows([[0.0, b1], [b1, 0.0]]));
        assert!(is_controllable::<f64, 2, 1, 2>(&a, &b));
        // Torque on the angle directly but not the rate: uncontrollable rate.
        let b_bad = Mat::<f64, 2, 1>::from_rows([[1.0], [0.0]]);
        assert!(!is_controllable::<f64, 2, 1, 2>(&a, &b_bad));
    }

    #[test]
    fn thesis_eq_3_52_observability_of_the_chosen_pair() {
        let at = Mat::<f64, 2, 2>::from_rows([[-8.0, 6.0], [-6.0, -8.0]]);
        let kt = Mat::<f64, 1, 2>::from_rows([[1.0, 1.0]]);
        assert!(is_observable::<f64, 2, 1, 2>(&at, &kt));
        let diag = Mat::<f64, 2, 2>::diag([-3.0, -3.0]);
        assert!(!is_observable::<f64, 2, 1, 2>(&diag, &kt), "repeated diagonal poles cannot be observed by one row");
    }
}

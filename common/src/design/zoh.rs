//! Zero-order-hold discretisation: `Ad = exp(A Ts)`,
//! `Bd = integral_0^Ts exp(A s) ds B`.
//!
//! Both come from one scaling-and-squaring pass on `E(t) = exp(A t)` and
//! `S(t) = integral_0^t exp(A s) ds`, using `E(2t) = E(t)^2` and
//! `S(2t) = (I + E(t)) S(t)`, with a Taylor series at the scaled step. This
//! is the exponential of the augmented matrix `[[A, B], [0, 0]] Ts` without
//! building it.

use super::DesignError;
use crate::matrix::Mat;
use crate::real::Real;

/// The discrete pair of `(A, B)` held over `ts`.
pub fn zoh<T: Real, const N: usize, const M: usize>(
    a: &Mat<T, N, N>,
    b: &Mat<T, N, M>,
    ts: T,
) -> Result<(Mat<T, N, N>, Mat<T, N, M>), DesignError> {
    if !(a.is_finite() && b.is_finite()) {
        return Err(DesignError::InvalidInput("A and B must be finite"));
    }
    if !(ts.is_finite() && ts > T::ZERO) {
        return Err(DesignError::InvalidInput("sample time must be finite and > 0"));
    }
    let (e, s) = exp_and_integral(a, ts, 14);
    Ok((e, s * *b))
}

/// `(exp(A t), integral_0^t exp(A s) ds)` with `terms` Taylor terms after scaling.
pub fn exp_and_integral<T: Real, const N: usize>(a: &Mat<T, N, N>, t: T, terms: u32) -> (Mat<T, N, N>, Mat<T, N, N>) {
    let half = T::from_f64(0.5);
    let mut h = t;
    let mut squarings = 0;
    let norm = a.norm_inf();
    while norm * h > T::from_f64(0.25) && squarings < 60 {
        h *= half;
        squarings += 1;
    }
    let id = Mat::<T, N, N>::identity();
    let ah = a.scale(h);
    // E = sum (Ah)^k / k!, S = h sum (Ah)^k / (k+1)!
    let mut term = id;
    let mut e = id;
    let mut s = id;
    for k in 1..=terms {
        term = (term * ah).scale(T::ONE / T::from_f64(k as f64));
        e = e + term;
        s = s + term.scale(T::ONE / T::from_f64((k + 1) as f64));
    }
    let mut s = s.scale(h);
    for _ in 0..squarings {
        s = (id + e) * s;
        e = e * e;
    }
    (e, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: partial sums of the series for exp(A T) and its integral.
    fn series<const N: usize>(a: &Mat<f64, N, N>, t: f64) -> (Mat<f64, N, N>, Mat<f64, N, N>) {
        let mut term = Mat::<f64, N, N>::identity();
        let mut e = term;
        let mut s = term.scale(t);
        for k in 1..40 {
            term = (term * *a).scale(t / k as f64);
            e = e + term;
            s = s + term.scale(t / (k + 1) as f64);
        }
        (e, s)
    }

    #[test]
    fn zoh_matches_a_truncated_series_reference() {
        let a = Mat::<f64, 3, 3>::from_rows([[0.0, 1.0, 0.0], [-2.0, -0.3, 5.0], [0.1, 0.0, -4.0]]);
        let b = Mat::<f64, 3, 1>::from_rows([[0.0], [1.0], [2.0]]);
        for ts in [0.01, 0.3, 2.0] {
            let (ad, bd) = zoh(&a, &b, ts).unwrap();
            let (e, s) = series(&a, ts);
            assert!((ad - e).max_abs() < 1e-12 * (1.0 + e.max_abs()), "ts {ts}");
            assert!((bd - s * b).max_abs() < 1e-12 * (1.0 + bd.max_abs()), "ts {ts}");
        }
    }

    #[test]
    fn double_integrator_has_the_textbook_zoh() {
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [0.0, 0.0]]);
        let b = Mat::<f64, 2, 1>::from_rows([[0.0], [2.0]]);
        let (ad, bd) = zoh(&a, &b, 0.01).unwrap();
        assert_eq!(ad, Mat::from_rows([[1.0, 0.01], [0.0, 1.0]]));
        assert!((bd[(0, 0)] - 2.0 * 0.01f64.powi(2) / 2.0).abs() < 1e-18);
        assert!((bd[(1, 0)] - 0.02).abs() < 1e-16);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = Mat::<f64, 1, 1>::from_rows([[f64::INFINITY]]);
        assert!(zoh(&a, &Mat::<f64, 1, 1>::identity(), 0.01).is_err());
        assert!(zoh(&Mat::<f64, 1, 1>::identity(), &Mat::<f64, 1, 1>::identity(), 0.0).is_err());
    }
}

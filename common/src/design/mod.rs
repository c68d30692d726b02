//! Control design: the linear-algebra tools of document 000's controllers.
//!
//! - [`ctrb`]: controllability and observability matrices and rank tests;
//! - [`sylvester`]: the Sylvester equation and pole placement by it
//!   (the thesis's "Lyapunov" design, `A P - P A~ = B K~`, `K = K~ P^-1`);
//! - [`zoh`]: zero-order-hold discretisation by the matrix exponential;
//! - [`bryson`]: Bryson's rule for LQR weights;
//! - [`riccati`]: discrete algebraic Riccati equation, steady-state DLQR, the
//!   one-step Riccati update, and the continuous LQR;
//! - [`attitude`]: the thesis's attitude models and their designs;
//! - [`predict`]: predicted step responses of one axis (host);
//! - [`margins`]: gain, phase and delay margins of one axis's sampled loop (host);
//! - [`qp`]: the convex QP solver of the MPC (OSQP's method, band-factorised).
//!
//! Every solver has an iteration limit and reports failure as a
//! [`DesignError`], never a panic or a NaN.

pub mod attitude;
pub mod bryson;
pub mod ctrb;
#[cfg(feature = "std")]
pub mod margins;
#[cfg(feature = "std")]
pub mod predict;
#[cfg(feature = "std")]
pub mod qp;
pub mod riccati;
pub mod scheduled;
pub mod sylvester;
#[cfg(feature = "design")]
pub mod trim;
pub mod zoh;

use core::fmt;

/// Why a design could not be computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DesignError {
    /// The pair (A, B) is not controllable.
    NotControllable,
    /// The pair (A~, K~) of the Sylvester design is not observable.
    NotObservable,
    /// A linear system to be solved is singular (what).
    Singular(&'static str),
    /// An iteration did not converge within its limit.
    NotConverged { iterations: u32 },
    /// No stabilising solution exists (an unstable mode cannot be controlled).
    NotStabilisable,
    /// An input is not finite or out of its domain (which).
    InvalidInput(&'static str),
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::NotControllable => write!(f, "the pair (A, B) is not controllable"),
            DesignError::NotObservable => write!(f, "the pair (A~, K~) is not observable; choose another K~"),
            DesignError::Singular(what) => write!(f, "singular matrix in {what}"),
            DesignError::NotConverged { iterations } => write!(f, "no convergence after {iterations} iterations"),
            DesignError::NotStabilisable => {
                write!(f, "the pair (A, B) is not stabilisable: no stabilising Riccati solution")
            }
            DesignError::InvalidInput(what) => write!(f, "invalid design input: {what}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DesignError {}

/// A complex number, for poles.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Complex<T> {
    pub re: T,
    pub im: T,
}

impl<T: crate::real::Real> Complex<T> {
    pub fn abs(&self) -> T {
        (self.re * self.re + self.im * self.im).sqrt()
    }

    /// `exp(self * t)`.
    pub fn exp_scaled(&self, t: T) -> Self {
        let r = (self.re * t).exp();
        Self { re: r * (self.im * t).cos(), im: r * (self.im * t).sin() }
    }
}

/// Eigenvalues of a 2x2 matrix (upper imaginary part first).
pub fn eig2<T: crate::real::Real>(m: &crate::matrix::Mat<T, 2, 2>) -> [Complex<T>; 2] {
    let half = T::from_f64(0.5);
    let tr = m.trace();
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let disc = tr * tr * T::from_f64(0.25) - det;
    if disc >= T::ZERO {
        let s = disc.sqrt();
        [Complex { re: tr * half + s, im: T::ZERO }, Complex { re: tr * half - s, im: T::ZERO }]
    } else {
        let s = (-disc).sqrt();
        [Complex { re: tr * half, im: s }, Complex { re: tr * half, im: -s }]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pole_maps_to_the_unit_disc_by_its_real_part() {
        assert_eq!(Complex { re: 3.0, im: -4.0 }.abs(), 5.0);
        // |exp(s Ts)| = exp(Re(s) Ts): inside the unit circle exactly when s is in the left half plane.
        let s = Complex { re: -8.0, im: 6.0 };
        let z = s.exp_scaled(0.01);
        assert!((z.abs() - (-0.08f64).exp()).abs() < 1e-15, "{z:?}");
        assert!((z.im.atan2(z.re) - 0.06).abs() < 1e-15, "{z:?}");
        assert!(Complex { re: 0.5, im: 6.0 }.exp_scaled(0.01).abs() > 1.0);
    }
}

//! Bryson's rule: diagonal LQR weights `1 / (largest acceptable value)^2`.
//!
//! Document 000 (eqs. 3.60-3.66) takes the acceptable *range* of each
//! quantity: +-90 deg gives 3.14 rad and `Q11 = 0.101`; +-400 deg/s gives
//! 13.96 rad/s and `Q22 = 0.005` (the Appendix's 0.0005 is a typo); +-10 on
//! each input gives 20 and `R = 0.0025 I`.

use super::DesignError;
use crate::matrix::Mat;
use crate::real::Real;

/// `diag(1 / span_i^2)`.
pub fn bryson<T: Real, const N: usize>(span: [T; N]) -> Result<Mat<T, N, N>, DesignError> {
    let mut d = [T::ZERO; N];
    for i in 0..N {
        if !(span[i].is_finite() && span[i] > T::ZERO) {
            return Err(DesignError::InvalidInput("Bryson spans must be finite and > 0"));
        }
        d[i] = T::ONE / (span[i] * span[i]);
    }
    Ok(Mat::diag(d))
}

/// The spans of document 000: angle range, rate range, input range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThesisSpans {
    pub angle_rad: f64,
    pub rate_rad_s: f64,
    pub input: f64,
}

/// eqs. 3.63, 3.65, 3.66 (3.14 is the document's rounded span, not pi).
#[allow(clippy::approx_constant)]
pub const THESIS_SPANS: ThesisSpans = ThesisSpans { angle_rad: 3.14, rate_rad_s: 13.96, input: 20.0 };

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_the_documents_weights() {
        let q = bryson([THESIS_SPANS.angle_rad, THESIS_SPANS.rate_rad_s]).unwrap();
        assert!((q[(0, 0)] - 0.101).abs() < 5e-4);
        assert!((q[(1, 1)] - 0.005).abs() < 2e-4, "{}", q[(1, 1)]);
        let r = bryson([THESIS_SPANS.input]).unwrap();
        assert_eq!(r[(0, 0)], 0.0025);
        assert!(bryson([0.0, 1.0]).is_err());
    }
}

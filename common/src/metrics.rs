//! Step-response metrics of a flight record, per axis: rise time (10-90 %),
//! overshoot, 2 % settling time, steady-state error and peak control effort,
//! of the attitude the vehicle measured (its estimate, as in a real flight
//! log); in simulation the estimation error is reported beside them.

use crate::record::RecordSample;

/// Metrics of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisMetrics {
    /// From the step to crossing 90 % after 10 % of it; `None` without a step
    /// or if the response never gets there.
    pub rise_time_s: Option<f64>,
    /// Largest excursion past the reference, in % of the step.
    pub overshoot_pct: Option<f64>,
    /// Last time outside the 2 % band (of the step, or of 1 deg without one).
    pub settling_time_s: Option<f64>,
    /// Mean error over the last 10 % of the record [rad].
    pub steady_state_error_rad: f64,
    /// RMS error after the step [rad].
    pub rms_error_rad: f64,
    pub max_abs_error_rad: f64,
    /// Largest |control input| (N, or N m for yaw).
    pub peak_effort: f64,
}

/// A step on one axis: from `from_rad` to `to_rad` at `at_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub at_s: f64,
    pub from_rad: f64,
    pub to_rad: f64,
}

/// RMS and largest |true - estimated| attitude of an axis, where the record
/// has the truth (simulation); `None` otherwise.
pub fn estimation_error(samples: &[RecordSample], axis: usize) -> Option<(f64, f64)> {
    let errs: Vec<f64> = samples
        .iter()
        .filter(|s| s.true_attitude_rad[axis].is_finite())
        .map(|s| crate::frame::wrap_pi(s.true_attitude_rad[axis] - s.attitude_rad[axis]))
        .collect();
    if errs.is_empty() {
        return None;
    }
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    Some((rms, errs.iter().map(|e| e.abs()).fold(0.0, f64::max)))
}

const NO_STEP_BAND_RAD: f64 = 1.0 * core::f64::consts::PI / 180.0;

/// Metrics of `axis` (0 roll, 1 pitch, 2 yaw) against the setpoint in the record.
pub fn axis_metrics(samples: &[RecordSample], axis: usize, step: Option<Step>) -> AxisMetrics {
    let t0 = step.map(|s| s.at_s).unwrap_or(0.0);
    let after: Vec<&RecordSample> = samples.iter().filter(|s| s.time_s >= t0 - 1e-9).collect();
    let err = |s: &RecordSample| crate::frame::wrap_pi(s.attitude_rad[axis] - s.setpoint_rad[axis]);
    let n = after.len().max(1);
    let tail = &after[after.len() - (after.len() / 10).max(1).min(after.len())..];
    let steady = tail.iter().map(|s| err(s)).sum::<f64>() / tail.len().max(1) as f64;
    let rms = (after.iter().map(|s| err(s).powi(2)).sum::<f64>() / n as f64).sqrt();
    let max_abs = after.iter().map(|s| err(s).abs()).fold(0.0, f64::max);
    let peak = samples.iter().map(|s| s.control[axis].abs()).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let (mut rise, mut overshoot) = (None, None);
    let settling = match step {
        Some(st) if (st.to_rad - st.from_rad).abs() > 1e-9 => {
            let span = st.to_rad - st.from_rad;
            let frac = |s: &RecordSample| (s.attitude_rad[axis] - st.from_rad) / span;
            let t10 = after.iter().find(|s| frac(s) >= 0.1).map(|s| s.time_s);
            let t90 = after.iter().find(|s| frac(s) >= 0.9).map(|s| s.time_s);
            if let (Some(a), Some(b)) = (t10, t90) {
                rise = Some(b - a);
            }
            let peak_frac = after.iter().map(|s| frac(s)).fold(f64::NEG_INFINITY, f64::max);
            overshoot = Some(((peak_frac - 1.0) * 100.0).max(0.0));
            let band = 0.02 * span.abs();
            settle_time(&after, |s| (s.attitude_rad[axis] - st.to_rad).abs() > band, t0)
        }
        _ => settle_time(&after, |s| err(s).abs() > NO_STEP_BAND_RAD, t0),
    };
    AxisMetrics {
        rise_time_s: rise,
        overshoot_pct: overshoot,
        settling_time_s: settling,
        steady_state_error_rad: steady,
        rms_error_rad: rms,
        max_abs_error_rad: max_abs,
        peak_effort: peak,
    }
}

/// Time from `t0` until the last sample outside the band; `None` if the
/// record ends outside it.
fn settle_time(after: &[&RecordSample], outside: impl Fn(&RecordSample) -> bool, t0: f64) -> Option<f64> {
    match after.iter().rposition(|s| outside(s)) {
        None => Some(0.0),
        Some(i) if i + 1 < after.len() => Some(after[i + 1].time_s - t0),
        Some(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second-order response y = 1 - e^{-zw t}(cos wd t + zw/wd sin wd t).
    fn response(zeta: f64, wn: f64) -> Vec<RecordSample> {
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        (0..1000)
            .map(|k| {
                let t = k as f64 * 0.01;
                let y = 1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin());
                let mut s = RecordSample { time_s: t, true_attitude_rad: [f64::NAN; 3], ..RecordSample::default() };
                s.setpoint_rad[0] = 1.0;
                s.attitude_rad[0] = y;
                s
            })
            .collect()
    }

    #[test]
    fn second_order_metrics_match_the_textbook() {
        let (z, w) = (0.5, 10.0);
        let m = axis_metrics(&response(z, w), 0, Some(Step { at_s: 0.0, from_rad: 0.0, to_rad: 1.0 }));
        let os = 100.0 * (-z * core::f64::consts::PI / (1.0f64 - z * z).sqrt()).exp();
        assert!((m.overshoot_pct.unwrap() - os).abs() < 0.5, "{m:?} vs {os}");
        // Rise time 10-90 % of zeta = 0.5 is about 1.64 / wn.
        assert!((m.rise_time_s.unwrap() - 0.164).abs() < 0.02, "{m:?}");
        // 2 % settling is about 4 / (zeta wn) = 0.8 s (envelope bound).
        let ts = m.settling_time_s.unwrap();
        assert!(ts > 0.5 && ts < 0.85, "{ts}");
        assert!(m.steady_state_error_rad.abs() < 1e-6);
    }

    #[test]
    fn a_response_that_never_arrives_has_no_rise_or_settling() {
        let mut r = response(0.5, 10.0);
        for s in &mut r {
            s.attitude_rad[0] *= 0.5;
        }
        let m = axis_metrics(&r, 0, Some(Step { at_s: 0.0, from_rad: 0.0, to_rad: 1.0 }));
        assert_eq!((m.rise_time_s, m.settling_time_s), (None, None));
        assert!((m.steady_state_error_rad + 0.5).abs() < 1e-3);
    }
}

//! Step-response metrics of a flight record, per axis: rise time (10-90 %),
//! overshoot, 2 % settling time, steady-state error and peak control effort,
//! of the attitude the vehicle measured (its estimate, as in a real flight
//! log); in simulation the estimation error is reported beside them.
//!
//! Crossings are read as a reader reads a plotted curve: a threshold is
//! crossed where the line between two samples meets it, and the peak is the
//! vertex of the parabola through the highest sample and its neighbours, so
//! that a 10 ms record gives figures finer than its grid.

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
    let peak_effort = samples.iter().map(|s| s.control[axis].abs()).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let (mut rise, mut overshoot) = (None, None);
    let settling = match step {
        Some(st) if (st.to_rad - st.from_rad).abs() > 1e-9 => {
            let span = st.to_rad - st.from_rad;
            let frac = |s: &RecordSample| (s.attitude_rad[axis] - st.from_rad) / span;
            if let (Some(a), Some(b)) = (crossing(&after, frac, 0.1), crossing(&after, frac, 0.9)) {
                rise = Some(b - a);
            }
            overshoot = peak(&after, frac).map(|p| ((p - 1.0) * 100.0).max(0.0));
            let band = 0.02 * span.abs();
            settle_time(&after, |s| (s.attitude_rad[axis] - st.to_rad).abs() - band, t0)
        }
        _ => settle_time(&after, |s| err(s).abs() - NO_STEP_BAND_RAD, t0),
    };
    AxisMetrics {
        rise_time_s: rise,
        overshoot_pct: overshoot,
        settling_time_s: settling,
        steady_state_error_rad: steady,
        rms_error_rad: rms,
        max_abs_error_rad: max_abs,
        peak_effort,
    }
}

/// When `f` first reaches `level`, on the line between the two samples
/// around it; `None` if it never does.
fn crossing(after: &[&RecordSample], f: impl Fn(&RecordSample) -> f64, level: f64) -> Option<f64> {
    let i = after.iter().position(|s| f(s) >= level)?;
    if i == 0 {
        return Some(after[0].time_s);
    }
    let (a, b) = (after[i - 1], after[i]);
    let (fa, fb) = (f(a), f(b));
    Some(a.time_s + (level - fa) / (fb - fa) * (b.time_s - a.time_s))
}

/// The largest value of `f`: at the highest sample, moved to the vertex of
/// the parabola through it and its neighbours when it is a strict maximum
/// between two (equally spaced) samples.
fn peak(after: &[&RecordSample], f: impl Fn(&RecordSample) -> f64) -> Option<f64> {
    let v: Vec<f64> = after.iter().map(|s| f(s)).collect();
    let (j, &y1) = v.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if j == 0 || j + 1 == v.len() {
        return Some(y1);
    }
    let (y0, y2) = (v[j - 1], v[j + 1]);
    let curvature = y0 - 2.0 * y1 + y2;
    if curvature >= 0.0 {
        return Some(y1);
    }
    let offset = 0.5 * (y0 - y2) / curvature;
    Some(y1 - 0.25 * (y0 - y2) * offset)
}

/// Time from `t0` until the response last enters its band for good, where
/// `outside` (how far outside the band, > 0 outside) meets zero between the
/// last sample outside and the next; `None` if the record ends outside it.
fn settle_time(after: &[&RecordSample], outside: impl Fn(&RecordSample) -> f64, t0: f64) -> Option<f64> {
    match after.iter().rposition(|s| outside(s) > 0.0) {
        None => Some(0.0),
        Some(i) if i + 1 < after.len() => {
            let (a, b) = (after[i], after[i + 1]);
            let (da, db) = (outside(a), outside(b));
            let t = a.time_s + da / (da - db) * (b.time_s - a.time_s);
            Some(t - t0)
        }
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

    #[test]
    fn crossings_are_read_between_samples_as_on_a_plotted_curve() {
        // A ramp to 1 over 1 s, sampled every 0.1 s, then held: 10 % at
        // 0.1 s, 90 % at 0.9 s whatever the grid; a grid shifted by 0.05 s
        // must give the same rise.
        let ramp = |shift: f64| -> Vec<RecordSample> {
            (0..40)
                .map(|k| {
                    let t = k as f64 * 0.1 + shift;
                    let mut s = RecordSample { time_s: t, ..RecordSample::default() };
                    s.setpoint_rad[0] = 1.0;
                    s.attitude_rad[0] = t.min(1.0);
                    s
                })
                .collect()
        };
        let step = Some(Step { at_s: 0.0, from_rad: 0.0, to_rad: 1.0 });
        for shift in [0.0, 0.05] {
            let m = axis_metrics(&ramp(shift), 0, step);
            assert!((m.rise_time_s.unwrap() - 0.8).abs() < 1e-9, "shift {shift}: {m:?}");
            // From above, down a line into the 2 % band at 1.3 s, then held at the reference.
            let mut down = ramp(shift);
            for s in &mut down {
                s.attitude_rad[0] = 1.0 + 0.1 * (1.5 - s.time_s).max(0.0);
            }
            let m = axis_metrics(&down, 0, step);
            assert!((m.settling_time_s.unwrap() - 1.3).abs() < 1e-9, "shift {shift}: {m:?}");
        }
        // The peak of a sampled parabola is its vertex, between samples.
        let hump: Vec<RecordSample> = (0..21)
            .map(|k| {
                let t = k as f64 * 0.1;
                let mut s = RecordSample { time_s: t, ..RecordSample::default() };
                s.setpoint_rad[0] = 1.0;
                s.attitude_rad[0] = 1.1 - (t - 1.03) * (t - 1.03);
                s
            })
            .collect();
        let m = axis_metrics(&hump, 0, step);
        assert!((m.overshoot_pct.unwrap() - 10.0).abs() < 1e-6, "{m:?}");
    }
}

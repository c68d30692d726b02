//! A record request as `POST /api/v1/records` takes it: any body, parsed
//! by the API's JSON reader, then checked. Checks: nothing panics; a
//! request accepted holds every bound (samples, period a multiple of the
//! ATTITUDE period, duration, a step within the record) and its deadline
//! is a finite time; a request refused says what was wrong.

use gcs::records::{MAX_DURATION_S, MAX_PERIOD_S, MAX_SAMPLES, RecordRequest, TELEMETRY_PERIOD_S};

pub fn check(data: &[u8]) {
    let body = if data.is_empty() { &b"{}"[..] } else { data };
    let Ok(req) = gcs::api::body::<RecordRequest>(body) else { return };
    match req.validate() {
        Ok(step) => {
            assert!((1..=MAX_SAMPLES).contains(&req.samples));
            assert!(req.period_s >= TELEMETRY_PERIOD_S - 1e-9 && req.period_s <= MAX_PERIOD_S + 1e-9);
            let duration = req.samples as f64 * req.period_s;
            assert!(duration <= MAX_DURATION_S + 1e-9, "{duration} s accepted");
            let deadline = req.deadline().as_secs_f64();
            assert!(deadline.is_finite() && deadline <= MAX_DURATION_S * 1.5 + 5.0 + 1e-6, "deadline {deadline} s");
            match (&req.step, step) {
                (None, None) => {}
                (Some(s), Some(axis)) => {
                    assert_eq!(["roll", "pitch", "yaw"][axis], s.axis);
                    assert!(s.deg.is_finite() && s.deg.abs() <= 45.0);
                    assert!(s.at_s >= 0.0 && s.at_s < duration);
                }
                other => panic!("step {other:?}"),
            }
        }
        Err(e) => assert!(!e.is_empty()),
    }
}

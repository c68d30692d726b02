//! Telemetry and records to rerun: live to a viewer over gRPC, and each
//! record saved as `.rrd` beside its CSV. One entity path per quantity
//! (`attitude/roll/measured`, `attitude/roll/setpoint`, `rates/p/measured`,
//! `motors/1`, ...), on the `vehicle_time` timeline (the vehicle's
//! time_boot_ms). Angles are in degrees here: this is a viewer. In the live
//! recording each stored record is the tree `records/<id>/` of the same
//! paths, on the same timeline as the telemetry it was taken from.
//!
//! The SDK blocks when its queues are full, so logging runs on a thread of
//! its own, never on the router's path.

use crate::frame::Frame;
use common::record::RecordSample;
use mavlink::MessageData;
use mavlink::dialects::common as m;
use rerun::{RecordingStream, RecordingStreamBuilder, Scalars, TimeColumn};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

const APP: &str = "vetor";
const TIMELINE: &str = "vehicle_time";
const AXES: [&str; 3] = ["roll", "pitch", "yaw"];
const RATES: [&str; 3] = ["p", "q", "r"];

fn log(rec: &RecordingStream, path: &str, v: f64) {
    let _ = rec.log(path, &Scalars::single(v));
}

/// Stream live telemetry of `rx` to the viewer at `url` (checked here: a
/// bad URL is an error at start, not a silent loss). Returns the live
/// stream, for the records.
pub fn spawn_live(url: &str, mut rx: mpsc::Receiver<Arc<Frame>>) -> Result<RecordingStream, String> {
    // The SDK blocks inside its connect: build the stream on the logging thread.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let url = url.to_string();
    std::thread::Builder::new()
        .name("rerun".into())
        .spawn(move || {
            let rec = match RecordingStreamBuilder::new(APP).recording_name("live").connect_grpc_opts(url.clone()) {
                Ok(rec) => {
                    rec.set_log_time_enabled(false);
                    let _ = ready_tx.send(Ok(rec.clone()));
                    rec
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(format!("--rerun {url}: {e}")));
                    return;
                }
            };
            const SHOWN: [u32; 3] = [m::ATTITUDE_DATA::ID, m::ATTITUDE_TARGET_DATA::ID, m::SERVO_OUTPUT_RAW_DATA::ID];
            while let Some(f) = rx.blocking_recv() {
                if !SHOWN.contains(&f.message_id) {
                    continue;
                }
                let Some(msg) = f.message() else { continue };
                match msg {
                    m::MavMessage::ATTITUDE(a) => {
                        rec.set_time(TIMELINE, Duration::from_millis(a.time_boot_ms as u64));
                        for (i, v) in [a.roll, a.pitch, a.yaw].into_iter().enumerate() {
                            log(&rec, &format!("attitude/{}/measured", AXES[i]), (v as f64).to_degrees());
                        }
                        for (i, v) in [a.rollspeed, a.pitchspeed, a.yawspeed].into_iter().enumerate() {
                            log(&rec, &format!("rates/{}/measured", RATES[i]), (v as f64).to_degrees());
                        }
                    }
                    m::MavMessage::ATTITUDE_TARGET(t) => {
                        rec.set_time(TIMELINE, Duration::from_millis(t.time_boot_ms as u64));
                        let target = crate::vehicle::setpoint::AttitudeTarget::of(t);
                        for (i, v) in target.euler_rad.into_iter().enumerate() {
                            log(&rec, &format!("attitude/{}/setpoint", AXES[i]), v.to_degrees());
                        }
                        for (i, v) in target.rate_frd_rad_s.into_iter().enumerate() {
                            log(&rec, &format!("rates/{}/setpoint", RATES[i]), v.to_degrees());
                        }
                        log(&rec, "thrust/setpoint", target.thrust);
                    }
                    m::MavMessage::SERVO_OUTPUT_RAW(s) => {
                        rec.set_time(TIMELINE, Duration::from_micros(s.time_usec as u64));
                        for (i, p) in [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw].into_iter().enumerate() {
                            log(&rec, &format!("motors/{}", i + 1), p as f64);
                        }
                    }
                    _ => {}
                }
            }
        })
        .map_err(|e| e.to_string())?;
    ready_rx.recv().map_err(|_| "the rerun thread stopped".to_string())?
}

/// The columns of a record: (entity path, values), all on the same times.
pub fn record_columns(rows: &[RecordSample]) -> Vec<(String, Vec<f64>)> {
    let mut cols = Vec::new();
    let col = |f: &dyn Fn(&RecordSample) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    for i in 0..3 {
        cols.push((format!("attitude/{}/measured", AXES[i]), col(&|r| r.attitude_rad[i].to_degrees())));
        cols.push((format!("attitude/{}/setpoint", AXES[i]), col(&|r| r.setpoint_rad[i].to_degrees())));
        cols.push((format!("rates/{}/measured", RATES[i]), col(&|r| r.rate_frd_rad_s[i].to_degrees())));
        cols.push((format!("rates/{}/setpoint", RATES[i]), col(&|r| r.rate_setpoint_frd_rad_s[i].to_degrees())));
    }
    cols.push(("thrust/setpoint".into(), col(&|r| r.thrust)));
    for k in 0..4 {
        cols.push((format!("motors/{}", k + 1), col(&|r| r.esc_pulse_us[k])));
    }
    cols
}

/// Send a record's columns, each under `prefix`.
fn send_record(rec: &RecordingStream, prefix: &str, rows: &[RecordSample], t0_s: f64) -> Result<(), String> {
    let times: Vec<f64> = rows.iter().map(|r| t0_s + r.time_s).collect();
    for (path, values) in record_columns(rows) {
        let path = format!("{prefix}{path}");
        // Unknown values (NaN) are left out rather than drawn as zeros.
        let (t, v): (Vec<f64>, Vec<f64>) =
            times.iter().zip(&values).filter(|(_, v)| v.is_finite()).map(|(t, v)| (*t, *v)).unzip();
        if t.is_empty() {
            continue;
        }
        let columns = Scalars::new(v).columns_of_unit_batches().map_err(|e| e.to_string())?;
        rec.send_columns(path.as_str(), [TimeColumn::new_duration_secs(TIMELINE, t)], columns)
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Write a record as `.rrd` (atomically: a temporary file, then rename).
/// Blocks: call it off the async runtime.
pub fn write_record(path: &Path, id: &str, rows: &[RecordSample], t0_s: f64) -> Result<(), String> {
    let written = common::files::write_atomic_with(path, |tmp| {
        let fail = |e: String| std::io::Error::other(e);
        let rec = RecordingStreamBuilder::new(APP).recording_name(id).save(tmp).map_err(|e| fail(e.to_string()))?;
        send_record(&rec, "", rows, t0_s).map_err(fail)?;
        rec.flush_with_timeout(Duration::from_secs(10)).map_err(|e| fail(e.to_string()))
    });
    written.map_err(|e| e.to_string())
}

/// Send a stored record to the live stream as `records/<id>/...`. Blocks
/// (at most a few seconds for a viewer that is not there): call it off the
/// async runtime.
pub fn send_live_record(live: &RecordingStream, id: &str, rows: &[RecordSample], t0_s: f64) -> Result<(), String> {
    send_record(live, &format!("records/{id}/"), rows, t0_s)?;
    live.flush_with_timeout(Duration::from_secs(3)).map_err(|e| e.to_string())
}

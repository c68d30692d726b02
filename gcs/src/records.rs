//! Flight records: a time series of the vehicle's attitude, setpoints and
//! motor outputs sampled on its own clock (time_boot_ms), with optional step
//! test, written as CSV (units in the header) plus JSON metadata.
//!
//! Samples sit on the grid `t0 + k * period`; a grid point with no ATTITUDE
//! is a gap, reported and never filled in. Files are written atomically
//! (temporary file, then rename): a failed write leaves nothing half done.
//! One record at a time; it can be cancelled, and however it ends (stored,
//! failed, cancelled, even a panic) the slot is freed.

use crate::frame::Frame;
use crate::vehicle::Hub;
use crate::vehicle::commands::command;
use crate::vehicle::setpoint::{AttitudeSetpoint, AttitudeTarget};
use common::excitation::ExcitationSpec;
use common::files::write_atomic;
use common::metrics::{Step, axis_metrics};
use common::record::{RecordSample, to_csv};
use mavlink::dialects::common as m;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, oneshot, watch};

use crate::sequence::SequenceLoss;

/// What to record.
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordRequest {
    #[serde(default = "default_samples")]
    pub samples: usize,
    #[serde(default = "default_period")]
    pub period_s: f64,
    #[serde(default)]
    pub step: Option<StepRequest>,
    /// An identification record: the excitation superposed on one axis's
    /// level setpoint (the ground station streams it).
    #[serde(default)]
    pub excitation: Option<ExcitationSpec>,
}

/// A step test: the ground station streams the setpoints.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StepRequest {
    pub axis: String,
    pub deg: f64,
    /// When the step comes, after the record starts [s].
    #[serde(default = "default_step_at")]
    pub at_s: f64,
}

fn default_samples() -> usize {
    1000
}
fn default_period() -> f64 {
    0.01
}
fn default_step_at() -> f64 {
    0.5
}

/// The record being taken, as the API lists it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecordStatus {
    pub id: String,
    pub status: Progress,
    pub samples: usize,
    pub period_s: f64,
    pub expected_duration_s: f64,
    pub step: Option<StepRequest>,
    pub excitation: Option<ExcitationSpec>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Progress {
    Recording,
    Cancelling,
}

/// A stored record's metadata (its `.json` file).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordMeta {
    pub id: String,
    pub created_unix: f64,
    pub created_utc: String,
    pub airframe: String,
    /// The controller's name, from the vehicle's CTRL_TYPE.
    pub controller: Option<String>,
    /// The vehicle's control parameters while it was taken.
    pub gains: std::collections::BTreeMap<String, f32>,
    pub link: String,
    pub vehicle: VehicleIds,
    pub samples_requested: usize,
    pub sample_count: usize,
    pub period_s: f64,
    pub start_time_boot_ms: Option<i64>,
    pub gaps: Vec<Gap>,
    /// Frames of the vehicle lost on the link (sequence numbers).
    pub sequence_gaps: u64,
    /// Frames the station itself fell behind on.
    pub frames_missed_by_station: u64,
    pub step: Option<StepRequest>,
    #[serde(default)]
    pub excitation: Option<ExcitationSpec>,
    pub metrics: Option<StepMetrics>,
    pub columns: Vec<String>,
    pub files: RecordFiles,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct VehicleIds {
    pub system_id: u8,
    pub component_id: u8,
}

/// Grid points with no ATTITUDE, never filled in.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gap {
    pub from_index: usize,
    pub to_index: usize,
    pub missing: usize,
    pub from_s: f64,
    pub to_s: f64,
}

/// A step test's response, in degrees at the interface.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepMetrics {
    pub axis: String,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: Option<f64>,
    pub settling_time_s: Option<f64>,
    pub steady_state_error_deg: f64,
    pub rms_error_deg: f64,
    /// Not measured on the station (the vehicle's control inputs are not streamed).
    pub peak_effort: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordFiles {
    pub csv: String,
    pub json: String,
    pub tlog: String,
    /// With the rerun feature.
    pub rrd: Option<String>,
}

/// The vehicle's ATTITUDE period: records sample on its multiples.
pub const TELEMETRY_PERIOD_S: f64 = 0.01;
/// Bounds of a request: the samples one record holds (12 MB of CSV), the
/// slowest sampling worth a record, and the longest record, so that one
/// request cannot hold the recorder for long.
pub const MAX_SAMPLES: usize = 100_000;
pub const MAX_PERIOD_S: f64 = 1.0;
pub const MAX_DURATION_S: f64 = 600.0;

impl RecordRequest {
    pub fn validate(&self) -> Result<Option<usize>, String> {
        if !(1..=MAX_SAMPLES).contains(&self.samples) {
            return Err(format!("samples must be 1..={MAX_SAMPLES} (asked {})", self.samples));
        }
        let ratio = self.period_s / TELEMETRY_PERIOD_S;
        if !(TELEMETRY_PERIOD_S - 1e-9..=MAX_PERIOD_S + 1e-9).contains(&self.period_s)
            || (ratio - ratio.round()).abs() > 1e-6
        {
            return Err(format!(
                "period_s must be {TELEMETRY_PERIOD_S}..={MAX_PERIOD_S} s and a multiple of the vehicle's \
                 ATTITUDE period ({TELEMETRY_PERIOD_S} s); asked {}",
                self.period_s
            ));
        }
        let duration = self.samples as f64 * self.period_s;
        if duration > MAX_DURATION_S + 1e-9 {
            return Err(format!(
                "a record lasts at most {MAX_DURATION_S} s (samples x period_s); {} x {} is {duration} s",
                self.samples, self.period_s
            ));
        }
        if let Some(e) = &self.excitation {
            if self.step.is_some() {
                return Err("a record has a step or an excitation, not both".into());
            }
            let sig = e.signal(TELEMETRY_PERIOD_S)?;
            if sig.start_s + sig.duration_s > duration + 1e-9 {
                return Err(format!("excitation: at_s + duration_s must end within the record ({duration} s)"));
            }
        }
        match &self.step {
            None => Ok(None),
            Some(s) => {
                let axis = ["roll", "pitch", "yaw"]
                    .iter()
                    .position(|a| *a == s.axis)
                    .ok_or_else(|| format!("step axis '{}' must be roll, pitch or yaw", s.axis))?;
                if !s.deg.is_finite() || s.deg.abs() > 45.0 {
                    return Err("step deg must be finite and within +-45".into());
                }
                if !s.at_s.is_finite() || s.at_s < 0.0 || s.at_s >= duration {
                    return Err(format!("step at_s must be within the record (0..{duration} s)"));
                }
                Ok(Some(axis))
            }
        }
    }

    /// How long the record may take in wall time before it is given up:
    /// half again its length, and 5 s for the vehicle to answer.
    pub fn deadline(&self) -> Duration {
        Duration::from_secs_f64(self.samples as f64 * self.period_s * 1.5 + 5.0)
    }
}

/// The record being taken.
#[derive(Debug)]
struct Active {
    info: RecordStatus,
    cancel: Option<oneshot::Sender<()>>,
    /// Closed when the record's task has freed the slot.
    done: watch::Receiver<()>,
}

/// How records that were not stored ended, the latest last.
const ENDINGS_KEPT: usize = 64;

/// The record store and the one record being taken.
#[derive(Clone, Debug)]
pub struct Records {
    dir: PathBuf,
    active: Arc<Mutex<Option<Active>>>,
    /// (id, why) of records that failed or were cancelled in this session.
    endings: Arc<Mutex<VecDeque<(String, String)>>>,
    link: String,
    airframe: String,
    /// The live rerun stream (`--rerun`): each record goes there too.
    #[cfg(feature = "rerun")]
    live: Option<rerun::RecordingStream>,
}

/// Frees the record slot however the record's task ends, a panic included.
struct Slot {
    active: Arc<Mutex<Option<Active>>>,
    _done: watch::Sender<()>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        // A poisoned lock still holds the slot: free it all the same.
        *self.active.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }
}

/// Why a record was not stored.
#[derive(Debug)]
enum Ended {
    Cancelled,
    Failed(String),
}

impl From<String> for Ended {
    fn from(e: String) -> Self {
        Ended::Failed(e)
    }
}

/// `YYYYMMDD-HHMMSS` in UTC.
pub fn utc_stamp(unix: f64) -> String {
    let secs = unix as i64;
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // Civil from days (H. Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let mo = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(mo <= 2);
    format!("{y:04}{mo:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Where the latest messages stand while sampling.
#[derive(Default)]
struct Latest {
    target: Option<m::ATTITUDE_TARGET_DATA>,
    servo: Option<m::SERVO_OUTPUT_RAW_DATA>,
    imu: Option<m::SCALED_IMU_DATA>,
}

impl Records {
    pub fn new(dir: PathBuf, link: String, airframe: String) -> std::io::Result<Self> {
        std::fs::create_dir_all(&dir)?;
        Ok(Self {
            dir,
            active: Default::default(),
            endings: Default::default(),
            link,
            airframe,
            #[cfg(feature = "rerun")]
            live: None,
        })
    }

    /// Also send every record to the live rerun stream, as the entity tree
    /// `records/<id>/`.
    #[cfg(feature = "rerun")]
    pub fn with_rerun(mut self, live: Option<rerun::RecordingStream>) -> Self {
        self.live = live;
        self
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The record in progress, if any.
    pub fn active(&self) -> Option<RecordStatus> {
        self.active.lock().expect("records").as_ref().map(|a| a.info.clone())
    }

    /// Why record `id` was not stored, if it failed (its `.error` file) or
    /// was cancelled in this session.
    pub fn ending(&self, id: &str) -> Option<String> {
        if let Some(e) = self.path(id, "error").and_then(|p| std::fs::read_to_string(p).ok()) {
            return Some(format!("failed: {e}"));
        }
        self.endings.lock().expect("records").iter().rev().find(|(i, _)| i == id).map(|(_, why)| why.clone())
    }

    fn ended(&self, id: &str, why: String) {
        let mut e = self.endings.lock().expect("records");
        if e.len() == ENDINGS_KEPT {
            e.pop_front();
        }
        e.push_back((id.to_string(), why));
    }

    /// Metadata of every stored record, newest first.
    pub fn list(&self) -> Vec<RecordMeta> {
        let mut v: Vec<RecordMeta> = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
            .filter_map(|e| std::fs::read(e.path()).ok())
            .filter_map(|b| serde_json::from_slice(&b).ok())
            .collect();
        v.sort_by(|a, b| b.created_unix.total_cmp(&a.created_unix));
        v
    }

    /// The airframe the records are of.
    pub fn airframe(&self) -> &str {
        &self.airframe
    }

    /// A record id is ours only if it names a file in our directory.
    pub fn path(&self, id: &str, ext: &str) -> Option<PathBuf> {
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return None;
        }
        let p = self.dir.join(format!("{id}.{ext}"));
        p.exists().then_some(p)
    }

    pub fn delete(&self, id: &str) -> bool {
        let mut any = {
            let mut e = self.endings.lock().expect("records");
            let before = e.len();
            e.retain(|(i, _)| i != id);
            e.len() != before
        };
        for ext in ["csv", "json", "tlog", "rrd", "error"] {
            if let Some(p) = self.path(id, ext) {
                any |= std::fs::remove_file(p).is_ok();
            }
        }
        any
    }

    /// Start a record; it runs in the background.
    pub async fn start(&self, hub: Hub, req: RecordRequest) -> Result<RecordStatus, (u16, String)> {
        let step_axis = req.validate().map_err(|e| (422, e))?;
        let Some((sys, comp)) = hub.vehicle_id().await else { return Err((503, "no vehicle connected".into())) };
        if (step_axis.is_some() || req.excitation.is_some()) && !hub.store.armed().await {
            return Err((409, "a step test or an excitation needs the vehicle armed and flying".into()));
        }
        let created = hub.clock.unix_s();
        let id = format!("rec-{}-{:03}", utc_stamp(created), ((created.fract()) * 1000.0) as u32);
        let info = RecordStatus {
            id: id.clone(),
            status: Progress::Recording,
            samples: req.samples,
            period_s: req.period_s,
            expected_duration_s: req.samples as f64 * req.period_s,
            step: req.step.clone(),
            excitation: req.excitation.clone(),
        };
        let (cancel_tx, cancel_rx) = oneshot::channel();
        let (done_tx, done_rx) = watch::channel(());
        {
            let mut a = self.active.lock().expect("records");
            if let Some(a) = a.as_ref() {
                let busy = &a.info.id;
                return Err((
                    409,
                    format!("record {busy} is being taken (POST /api/v1/records/{busy}/cancel ends it)"),
                ));
            }
            *a = Some(Active { info: info.clone(), cancel: Some(cancel_tx), done: done_rx });
        }
        let slot = Slot { active: self.active.clone(), _done: done_tx };
        let this = self.clone();
        let rx = hub.subscribe();
        tokio::spawn(async move {
            let outcome = this.take(hub, rx, cancel_rx, (sys, comp), req, step_axis, &id, created).await;
            match outcome {
                Ok(()) => {}
                Err(Ended::Cancelled) => {
                    eprintln!("gcs: record {id} cancelled");
                    this.ended(&id, "cancelled".into());
                }
                Err(Ended::Failed(e)) => {
                    eprintln!("gcs: record {id} failed: {e}");
                    let _ = std::fs::write(this.dir.join(format!("{id}.error")), &e);
                    this.ended(&id, format!("failed: {e}"));
                }
            }
            // The ending is known before the slot is free.
            drop(slot);
        });
        Ok(info)
    }

    /// Cancel record `id` if it is the one being taken: nothing of it is
    /// stored, a step test's setpoint goes back to level. Answers once the
    /// slot is free.
    pub async fn cancel(&self, id: &str) -> Result<(), (u16, String)> {
        let mut done = {
            let mut a = self.active.lock().expect("records");
            match a.as_mut() {
                Some(a) if a.info.id == id => {
                    if let Some(c) = a.cancel.take() {
                        let _ = c.send(());
                    }
                    a.info.status = Progress::Cancelling;
                    a.done.clone()
                }
                _ if self.path(id, "json").is_some() => {
                    return Err((409, format!("record '{id}' is finished, not in progress")));
                }
                _ => return Err((404, format!("no record '{id}' in progress"))),
            }
        };
        // The task stops at its next wake-up (a frame, a 20 ms tick): the
        // sender side closes when the slot is free.
        match tokio::time::timeout(Duration::from_secs(5), done.changed()).await {
            Ok(_) => Ok(()),
            Err(_) => Err((504, format!("record '{id}' was asked to stop and has not yet"))),
        }
    }

    #[allow(clippy::too_many_arguments)]
    async fn take(
        &self,
        hub: Hub,
        mut rx: broadcast::Receiver<Arc<Frame>>,
        mut cancel: oneshot::Receiver<()>,
        (sys, comp): (u8, u8),
        req: RecordRequest,
        step_axis: Option<usize>,
        id: &str,
        created: f64,
    ) -> Result<(), Ended> {
        // Until the cache has it, the table's default (the vehicle's own until changed).
        let hover = match hub.store.param("THR_HOVER").await {
            Some(p) => p.value,
            None => common::param::ParamSet::default().f32(common::param::THR_HOVER),
        } as f64;
        let period_ms = (req.period_s * 1000.0).round() as i64;
        let mut samples: Vec<Option<RecordSample>> = vec![None; req.samples];
        let mut latest = Latest::default();
        let mut t0: Option<i64> = None;
        // Every frame of the vehicle's on its link, not only ATTITUDE: the
        // sequence numbers count them all.
        let mut link_loss = SequenceLoss::default();
        let mut missed_here = 0u64;
        let mut cancelled = false;
        let deadline = tokio::time::Instant::now() + req.deadline();
        let mut tlog = Vec::new();
        let mut setpoint_tick = tokio::time::interval(Duration::from_millis(20));
        let excitation = req.excitation.as_ref().and_then(|e| e.signal(TELEMETRY_PERIOD_S).ok());
        let streams_setpoint = step_axis.is_some() || excitation.is_some();
        // The ESC pulses every sample (identification reads the input from
        // them): SERVO_OUTPUT_RAW at the record's period, its default after.
        if excitation.is_some() {
            let interval_us = (req.period_s * 1e6) as f32;
            let _ =
                command(&hub, m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [36.0, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0])
                    .await;
        }
        // The step comes on the record's timeline, the vehicle's clock: a
        // vehicle slower than real time (firmware in the loop on a busy
        // machine) gets it at the same point of its flight.
        let mut record_time_s = 0.0;
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
                _ = &mut cancel => { cancelled = true; break }
                _ = setpoint_tick.tick(), if streams_setpoint => {
                    let mut sp = AttitudeSetpoint::level(hover);
                    if let (Some(st), Some(axis)) = (req.step.as_ref(), step_axis)
                        && record_time_s >= st.at_s
                    {
                        sp.euler_rad[axis] = st.deg.to_radians();
                        if axis != 2 {
                            sp.thrust = hover / st.deg.to_radians().cos();
                        }
                    }
                    if let Some(e) = &excitation {
                        sp.euler_rad[e.axis] += e.value_rad(record_time_s);
                    }
                    hub.held.set(sp.message(sys, comp));
                    hub.send(sp.message(sys, comp)).await;
                }
                f = rx.recv() => {
                    let f = match f {
                        Ok(f) => f,
                        // Frames this task fell behind on are no loss on the link.
                        Err(broadcast::error::RecvError::Lagged(n)) => { missed_here += n; link_loss.restart(); continue }
                        Err(_) => break,
                    };
                    if f.system_id != sys { continue }
                    if f.component_id == comp && f.from_vehicle_link() {
                        link_loss.see(f.sequence);
                    }
                    if t0.is_some() {
                        crate::tlog::record(&f, &mut tlog);
                    }
                    match f.message() {
                        Some(m::MavMessage::ATTITUDE_TARGET(t)) => latest.target = Some(t.clone()),
                        Some(m::MavMessage::SCALED_IMU(i)) => latest.imu = Some(i.clone()),
                        Some(m::MavMessage::SERVO_OUTPUT_RAW(s)) => {
                            latest.servo = Some(s.clone());
                            // The pulses of a sample already taken (they may
                            // come after its ATTITUDE): by the vehicle's clock.
                            if let Some(start) = t0 {
                                let off = (s.time_usec / 1000) as i64 - start;
                                let k = ((off as f64) / period_ms as f64).round() as i64;
                                if off >= 0 && (off - k * period_ms).abs() * 4 <= period_ms
                                    && let Some(Some(row)) = samples.get_mut(k as usize)
                                {
                                    row.esc_pulse_us = pulses(s);
                                }
                            }
                        }
                        Some(m::MavMessage::ATTITUDE(a)) => {
                            let t = a.time_boot_ms as i64;
                            let start = *t0.get_or_insert(t);
                            let off = t - start;
                            if off < 0 { continue }
                            record_time_s = off as f64 * 1e-3;
                            let k = ((off as f64) / period_ms as f64).round() as i64;
                            if (off - k * period_ms).abs() * 4 > period_ms { continue }
                            let k = k as usize;
                            if k >= req.samples { break }
                            if samples[k].is_none() {
                                samples[k] = Some(sample(k as f64 * req.period_s, a, &latest));
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        // Back to level when a step test ends, and held there.
        if streams_setpoint {
            let level = AttitudeSetpoint::level(hover).message(sys, comp);
            hub.held.set(level.clone());
            hub.send(level).await;
        }
        if excitation.is_some() {
            let _ = command(&hub, m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [36.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
        }
        if cancelled {
            return Err(Ended::Cancelled);
        }
        let gaps = gaps_of(&samples, req.period_s);
        let rows: Vec<RecordSample> = samples.into_iter().flatten().collect();
        if rows.is_empty() {
            return Err(Ended::Failed("no ATTITUDE arrived from the vehicle".into()));
        }
        let metrics = match (step_axis, &req.step) {
            (Some(axis), Some(st)) => {
                let m =
                    axis_metrics(&rows, axis, Some(Step { at_s: st.at_s, from_rad: 0.0, to_rad: st.deg.to_radians() }));
                Some(StepMetrics {
                    axis: st.axis.clone(),
                    rise_time_s: m.rise_time_s,
                    overshoot_pct: m.overshoot_pct,
                    settling_time_s: m.settling_time_s,
                    steady_state_error_deg: m.steady_state_error_rad.to_degrees(),
                    rms_error_deg: m.rms_error_rad.to_degrees(),
                    peak_effort: None,
                })
            }
            _ => None,
        };
        let (controller, gains) = {
            let st = hub.store.vehicle().await;
            let ctrl = st
                .param("CTRL_TYPE")
                .map(|p| p.value as usize)
                .and_then(|i| common::param::controller::NAMES.get(i).map(|n| n.to_string()));
            let gains = common::param::PARAMS
                .iter()
                .filter(|p| ["control", "pole placement", "lqr", "pid", "estimator"].contains(&p.group))
                .filter_map(|p| st.param(p.name).map(|e| (p.name.to_string(), e.value)))
                .collect();
            (ctrl, gains)
        };
        let meta = RecordMeta {
            id: id.to_string(),
            created_unix: created,
            created_utc: utc_stamp(created),
            airframe: self.airframe.clone(),
            controller,
            gains,
            link: self.link.clone(),
            vehicle: VehicleIds { system_id: sys, component_id: comp },
            samples_requested: req.samples,
            sample_count: rows.len(),
            period_s: req.period_s,
            start_time_boot_ms: t0,
            gaps,
            sequence_gaps: link_loss.lost(),
            frames_missed_by_station: missed_here,
            step: req.step.clone(),
            excitation: req.excitation.clone(),
            metrics,
            columns: common::record::CSV_HEADER.split(',').map(str::to_string).collect(),
            files: RecordFiles {
                csv: format!("{id}.csv"),
                json: format!("{id}.json"),
                tlog: format!("{id}.tlog"),
                rrd: cfg!(feature = "rerun").then(|| format!("{id}.rrd")),
            },
        };
        Ok(self.store(&meta, rows, &tlog).await?)
    }

    /// Write the record's files (CSV, tlog, rrd, then the metadata last,
    /// each atomically): a failure leaves none of them.
    async fn store(&self, meta: &RecordMeta, rows: Vec<RecordSample>, tlog: &[u8]) -> Result<(), String> {
        let id = &meta.id;
        #[cfg(feature = "rerun")]
        let t0_s = meta.start_time_boot_ms.unwrap_or(0) as f64 / 1000.0;
        // Made again if it went away while the daemon ran.
        std::fs::create_dir_all(&self.dir)
            .map_err(|e| format!("cannot make the records directory {}: {e}", self.dir.display()))?;
        let csv_path = self.dir.join(format!("{id}.csv"));
        write_atomic(&csv_path, to_csv(&rows).as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", csv_path.display()))?;
        let tlog_path = self.dir.join(format!("{id}.tlog"));
        if let Err(e) = write_atomic(&tlog_path, tlog) {
            let _ = std::fs::remove_file(&csv_path);
            return Err(format!("cannot write {}: {e}", tlog_path.display()));
        }
        #[cfg(feature = "rerun")]
        {
            let (path, id2, rows2) = (self.dir.join(format!("{id}.rrd")), id.to_string(), rows.clone());
            tokio::task::spawn_blocking(move || crate::rerun_sink::write_record(&path, &id2, &rows2, t0_s))
                .await
                .map_err(|e| e.to_string())?
                .map_err(|e| {
                    let _ = std::fs::remove_file(&csv_path);
                    let _ = std::fs::remove_file(&tlog_path);
                    format!("cannot write {id}.rrd: {e}")
                })?;
        }
        let json_path = self.dir.join(format!("{id}.json"));
        if let Err(e) = write_atomic(&json_path, serde_json::to_string_pretty(meta).expect("json").as_bytes()) {
            for ext in ["csv", "tlog", "rrd"] {
                let _ = std::fs::remove_file(self.dir.join(format!("{id}.{ext}")));
            }
            return Err(format!("cannot write {}: {e}", json_path.display()));
        }
        // Stored: the viewer gets it as well, off the runtime (the SDK
        // blocks when its queue is full), and its trouble is no failure of
        // the record.
        #[cfg(feature = "rerun")]
        if let Some(live) = self.live.clone() {
            let id = id.to_string();
            tokio::task::spawn_blocking(move || {
                if let Err(e) = crate::rerun_sink::send_live_record(&live, &id, &rows, t0_s) {
                    eprintln!("gcs: record {id} not sent to the rerun viewer: {e}");
                }
            });
        }
        Ok(())
    }
}

/// The runs of grid points with no sample.
fn gaps_of(samples: &[Option<RecordSample>], period_s: f64) -> Vec<Gap> {
    let mut gaps = Vec::new();
    let mut k = 0;
    while k < samples.len() {
        if samples[k].is_none() {
            let from = k;
            while k < samples.len() && samples[k].is_none() {
                k += 1;
            }
            gaps.push(Gap {
                from_index: from,
                to_index: k - 1,
                missing: k - from,
                from_s: from as f64 * period_s,
                to_s: (k - 1) as f64 * period_s,
            });
        } else {
            k += 1;
        }
    }
    gaps
}

fn pulses(s: &m::SERVO_OUTPUT_RAW_DATA) -> [f64; 4] {
    [s.servo1_raw as f64, s.servo2_raw as f64, s.servo3_raw as f64, s.servo4_raw as f64]
}

/// SCALED_IMU's specific force [m/s^2] (it counts milli-g).
fn accel(i: &m::SCALED_IMU_DATA) -> [f64; 3] {
    [i.xacc, i.yacc, i.zacc].map(|a| a as f64 * 9.80665e-3)
}

fn sample(t: f64, a: &m::ATTITUDE_DATA, latest: &Latest) -> RecordSample {
    let (sp, rate_sp, thrust) = match latest.target.as_ref().map(AttitudeTarget::of) {
        Some(t) => (t.euler_rad, t.rate_frd_rad_s, t.thrust),
        None => ([f64::NAN; 3], [f64::NAN; 3], f64::NAN),
    };
    // The pulses of this sample, or the last ones when the vehicle sends
    // them less often than ATTITUDE; a later SERVO_OUTPUT_RAW of this
    // sample replaces them.
    let esc = latest.servo.as_ref().map(pulses).unwrap_or([f64::NAN; 4]);
    RecordSample {
        time_s: t,
        setpoint_rad: sp,
        attitude_rad: [a.roll as f64, a.pitch as f64, a.yaw as f64],
        rate_setpoint_frd_rad_s: rate_sp,
        rate_frd_rad_s: [a.rollspeed as f64, a.pitchspeed as f64, a.yawspeed as f64],
        control: [f64::NAN; 3],
        thrust,
        esc_pulse_us: esc,
        true_attitude_rad: [f64::NAN; 3],
        accel_frd_m_s2: latest.imu.as_ref().map_or([f64::NAN; 3], accel),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps_are_calendar_dates() {
        assert_eq!(utc_stamp(0.0), "19700101-000000");
        assert_eq!(utc_stamp(1_798_000_000.0), "20261223-042640");
    }

    #[test]
    fn requests_are_checked() {
        let r = |s: &str| serde_json::from_str::<RecordRequest>(s).unwrap().validate();
        assert_eq!(r("{}"), Ok(None));
        assert_eq!(r(r#"{"step": {"axis": "roll", "deg": 10}}"#), Ok(Some(0)));
        let chirp =
            r#""kind": "chirp", "axis": "pitch", "amplitude_deg": 5, "f0_hz": 0.3, "f1_hz": 4, "duration_s": 8"#;
        assert_eq!(r(&format!(r#"{{"excitation": {{{chirp}}}}}"#)), Ok(None));
        let both = format!(r#"{{"step": {{"axis": "roll", "deg": 10}}, "excitation": {{{chirp}}}}}"#);
        assert!(r(&both).unwrap_err().contains("not both"));
        let long = format!(r#"{{"samples": 500, "excitation": {{{chirp}}}}}"#);
        assert!(r(&long).unwrap_err().contains("within the record"), "an 8 s chirp from 0.5 s in a 5 s record");
        let loud = r#"{"excitation": {"kind": "doublet", "axis": "roll", "amplitude_deg": 40, "duration_s": 2}}"#;
        assert!(r(loud).unwrap_err().contains("amplitude"));
        assert!(r(r#"{"period_s": 0.005}"#).unwrap_err().contains("multiple"));
        assert!(r(r#"{"period_s": 0.015}"#).unwrap_err().contains("multiple"));
        assert!(r(r#"{"samples": 0}"#).is_err());
        assert!(r(r#"{"step": {"axis": "spin", "deg": 10}}"#).unwrap_err().contains("roll, pitch or yaw"));
        assert!(serde_json::from_str::<RecordRequest>(r#"{"sample": 5}"#).is_err());
    }

    #[test]
    fn requests_past_the_bounds_are_refused_naming_the_bound() {
        let r = |s: &str| serde_json::from_str::<RecordRequest>(s).unwrap().validate();
        // 1e15 s periods: the deadline of such a record does not fit a Duration.
        assert!(r(r#"{"samples": 100000, "period_s": 1e15}"#).unwrap_err().contains("period_s must be 0.01..=1 s"));
        assert!(r(r#"{"period_s": 1.01}"#).unwrap_err().contains("period_s must be 0.01..=1 s"));
        assert!(r(r#"{"period_s": 0}"#).unwrap_err().contains("period_s must be 0.01..=1 s"));
        assert!(r(r#"{"samples": 100001}"#).unwrap_err().contains("samples must be 1..=100000"));
        assert!(r(r#"{"samples": 60001}"#).unwrap_err().contains("at most 600 s"));
        assert!(r(r#"{"samples": 601, "period_s": 1}"#).unwrap_err().contains("at most 600 s"));
        // The largest of each are taken, and their deadline is finite.
        for ok in
            [r#"{"samples": 60000}"#, r#"{"samples": 600, "period_s": 1}"#, r#"{"samples": 100000, "period_s": 0.01}"#]
        {
            let req = serde_json::from_str::<RecordRequest>(ok).unwrap();
            if req.samples as f64 * req.period_s <= MAX_DURATION_S {
                assert_eq!(req.validate(), Ok(None), "{ok}");
                assert!(req.deadline() <= Duration::from_secs(905), "{ok}");
            }
        }
        assert_eq!(r(r#"{"samples": 3000, "period_s": 0.2}"#), Ok(None));
    }

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = std::env::temp_dir().join(format!("vetor-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("missing-dir").join("x.csv");
        assert!(write_atomic(&p, b"data").is_err());
        assert!(!p.exists());
        let ok = dir.join("x.csv");
        write_atomic(&ok, b"data").unwrap();
        assert_eq!(std::fs::read(&ok).unwrap(), b"data");
        assert!(std::fs::read_dir(&dir).unwrap().flatten().all(|e| !e.path().to_string_lossy().ends_with(".tmp")));
        std::fs::remove_dir_all(&dir).ok();
    }
}

//! The station in-process, against fc's own `Vehicle` as the vehicle: the
//! router, parameters, commands and records, on tokio's paused clock (a
//! 10 s record takes a fraction of a second) and with no socket.
//!
//! The vehicle sits level and still (its IMU reads gravity only) on the
//! vehicle link; a second endpoint plays another ground station.

use common::airframe::Airframe;
use common::param::{self, ParamSet, Refusal};
use fc::core::StepInput;
use fc::hal::ImuReading;
use fc::link::framer::{Decoder, MAX_FRAME_LEN};
use fc::link::outbound::Encoder;
use fc::vehicle::{Vehicle, VehicleConfig};
use gcs::clock::Clock;
use gcs::records::{RecordRequest, Records};
use gcs::router::Outbound;
use gcs::router::plane::Io;
use gcs::station::{Builder, Routing, Station};
use gcs::transport::Wiring;
use gcs::vehicle::commands::command;
use gcs::vehicle::params::{self as vp, SetError};
use gcs::vehicle::setpoint::AttitudeSetpoint;
use mavlink::MavlinkVersion;
use mavlink::dialects::common as m;
use std::sync::{Arc, Mutex};
use std::time::{Duration, UNIX_EPOCH};
use tokio::sync::mpsc;
use tokio::time::Instant;

const SAMPLE: Duration = Duration::from_millis(10);
const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

/// fc's vehicle, stepped every 10 ms of the (paused) clock on a level,
/// still IMU, its frames going to the station as a serial link's would.
async fn fly(vehicle: Arc<Mutex<Vehicle>>, wiring: Wiring, mut from_station: mpsc::Receiver<Outbound>) {
    let t0 = Instant::now();
    let mut tick = tokio::time::interval(SAMPLE);
    let (mut encoder, mut decoder) = (Encoder::new(MavlinkVersion::V2), Decoder::default());
    let level = ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -9.80665] };
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let time_us = t0.elapsed().as_micros() as u64;
                let mut bytes = Vec::new();
                {
                    let mut v = vehicle.lock().unwrap();
                    v.step(&StepInput { time_us, imu: Ok(level), rc: None, battery_pin_v: None });
                    let mut buf = [0u8; MAX_FRAME_LEN];
                    while let Some(msg) = v.pop() {
                        if let Some(n) = v.encode(&msg, &mut encoder, &mut buf) {
                            bytes.extend_from_slice(&buf[..n]);
                        }
                    }
                }
                wiring.ingest(&mut decoder, None, &bytes).await;
            }
            out = from_station.recv() => {
                let Some(out) = out else { return };
                vehicle.lock().unwrap().receive(t0.elapsed().as_micros() as u64, &out.frame.raw);
            }
        }
    }
}

/// Another ground station on the second endpoint (system 255).
struct Client {
    wiring: Wiring,
    rx: mpsc::Receiver<Outbound>,
    decoder: Decoder,
    sequence: u8,
}

impl Client {
    async fn send(&mut self, msg: m::MavMessage) {
        let h = mavlink::MavHeader { system_id: 255, component_id: 190, sequence: self.sequence };
        self.sequence = self.sequence.wrapping_add(1);
        let mut bytes = Vec::new();
        mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, h, &msg).unwrap();
        self.wiring.ingest(&mut self.decoder, None, &bytes).await;
    }

    /// The first routed message `pred` takes, within `timeout`.
    async fn expect<T>(&mut self, timeout: Duration, mut pred: impl FnMut(&m::MavMessage) -> Option<T>) -> Option<T> {
        let deadline = Instant::now() + timeout;
        while let Ok(Some(out)) = tokio::time::timeout_at(deadline, self.rx.recv()).await {
            if let Some(t) = out.frame.message().and_then(&mut pred) {
                return Some(t);
            }
        }
        None
    }
}

struct InProcess {
    station: Station,
    vehicle: Arc<Mutex<Vehicle>>,
    client: Client,
    dir: std::path::PathBuf,
}

impl InProcess {
    async fn start(name: &str) -> Self {
        let mut b = Builder::new(Routing::Task, None, Duration::from_secs(5)).unwrap();
        let vehicle = Arc::new(Mutex::new(
            Vehicle::new(&Airframe::quad_plus(), ParamSet::default(), VehicleConfig::default()).unwrap(),
        ));
        let (w, (tx, rx)) = (b.wiring("vehicle".into()), mpsc::channel(1024));
        b.endpoint(w.clone(), Io::Queue(tx));
        tokio::spawn(fly(vehicle.clone(), w, rx));
        let (w, (tx, rx)) = (b.wiring("client".into()), mpsc::channel(4096));
        b.endpoint(w.clone(), Io::Queue(tx));
        let client = Client { wiring: w, rx, decoder: Decoder::default(), sequence: 0 };
        let station = b.start(254, Clock::starting_at(UNIX_EPOCH + Duration::from_secs(1_800_000_000))).unwrap();
        let dir = std::env::temp_dir().join(format!("vetor-station-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let s = Self { station, vehicle, client, dir };
        // Connected once the vehicle's heartbeat is in the store.
        for _ in 0..50 {
            if s.station.hub.vehicle_id().await.is_some() {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        panic!("no heartbeat from the in-process vehicle");
    }

    fn param(&self, name: &str) -> f32 {
        let v = self.vehicle.lock().unwrap();
        v.params().f32(param::find(name).unwrap())
    }

    /// The vehicle's ESC pulses at its last sample.
    fn esc_us(&self) -> [u16; 4] {
        self.vehicle.lock().unwrap().core().telemetry().outputs.esc_pulse_us
    }

    /// Arm once the attitude estimate has aligned (1 s of still samples).
    async fn arm(&self) {
        while !self.vehicle.lock().unwrap().core().telemetry().aligned {
            self.after(SAMPLE).await;
        }
        let (r, why) = command(&self.station.hub, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM).await.unwrap();
        assert_eq!(r, m::MavResult::MAV_RESULT_ACCEPTED, "{why:?}");
    }

    /// Wait `t` of the (paused) clock while the vehicle runs.
    async fn after(&self, t: Duration) {
        tokio::time::sleep(t).await;
    }
}

#[tokio::test(start_paused = true)]
async fn the_router_joins_the_vehicle_and_another_station_both_ways() {
    let mut s = InProcess::start("router").await;
    assert_eq!(s.station.hub.vehicle_id().await, Some((1, 1)));
    // The vehicle's telemetry reaches the other station...
    let att = s.client.expect(Duration::from_secs(2), |m| matches!(m, m::MavMessage::ATTITUDE(_)).then_some(()));
    assert!(att.await.is_some(), "no ATTITUDE routed to the second station");
    // ...and that station's request reaches the vehicle, whose answer comes back to it.
    s.client
        .send(m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "PP_ZETA".into(),
        }))
        .await;
    let value = s.client.expect(Duration::from_secs(2), |m| match m {
        m::MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("PP_ZETA") => Some(p.param_value),
        _ => None,
    });
    assert_eq!(value.await, Some(0.8));
    // The station's own messages (its 1 Hz heartbeat) reach the other station too.
    let hb = s.client.expect(Duration::from_secs(3), |m| match m {
        m::MavMessage::HEARTBEAT(h) if h.mavtype == m::MavType::MAV_TYPE_GCS => Some(()),
        _ => None,
    });
    assert!(hb.await.is_some());
    let counts = &s.station.endpoints;
    assert!(counts[0].1.rx_frames.load(std::sync::atomic::Ordering::Relaxed) > 0);
}

#[tokio::test(start_paused = true)]
async fn parameters_change_on_the_vehicle_or_stay_with_the_reason() {
    let s = InProcess::start("params").await;
    let hub = &s.station.hub;
    let e = vp::set(hub, "PP_OMEGA_N", 12.5).await.unwrap();
    assert_eq!(e.value, 12.5);
    assert_eq!(s.param("PP_OMEGA_N"), 12.5, "the vehicle holds the new value");
    // Checked in the station: nothing is sent.
    let bad = vp::set(hub, "PP_OMEGA_N", 1e9).await;
    assert!(matches!(bad, Err(SetError::Invalid(_))), "{bad:?}");
    assert_eq!(s.param("PP_OMEGA_N"), 12.5);
    // Refused by the vehicle: the controller changes only while disarmed.
    s.arm().await;
    match vp::set(hub, "CTRL_TYPE", 1.0).await {
        Err(SetError::Rejected { current, refusal, reason }) => {
            assert_eq!(current, 0.0);
            assert_eq!(refusal, Some(Refusal::PermissionDenied));
            assert!(reason.is_some_and(|r| r.contains("disarmed")));
        }
        other => panic!("CTRL_TYPE changed while armed: {other:?}"),
    }
    assert_eq!(s.param("CTRL_TYPE"), 0.0, "the old controller stays in force");
    // The cache holds the whole table once the fetcher has run.
    s.after(Duration::from_secs(2)).await;
    let cached = hub.store.vehicle().await;
    assert_eq!(cached.params.len(), param::PARAMS.len());
    assert_eq!(cached.param("PP_OMEGA_N").map(|p| p.value), Some(12.5));
}

#[tokio::test(start_paused = true)]
async fn arming_spins_the_motors_and_disarming_stops_them() {
    let s = InProcess::start("commands").await;
    let hub = &s.station.hub;
    let idle = s.esc_us();
    // Before the estimate has aligned: refused for now, with the reason, and the motors stay still.
    let (r, why) = command(hub, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM).await.unwrap();
    assert_eq!(r, m::MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(why.is_some_and(|w| w.contains("not aligned")));
    s.after(Duration::from_millis(100)).await;
    assert_eq!(s.esc_us(), idle);
    s.arm().await;
    s.after(Duration::from_millis(200)).await;
    assert!(hub.store.armed().await, "the heartbeat says armed");
    assert_eq!(s.esc_us(), idle, "armed at zero thrust: the motors wait for thrust");
    // Half thrust, level, streamed by the station: every motor spins up.
    hub.held.set(AttitudeSetpoint::level(0.5).message(1, 1));
    s.after(Duration::from_millis(300)).await;
    let spinning = s.esc_us();
    assert!(spinning.iter().all(|&p| p > idle[0] + 200), "thrust 0.5: {spinning:?}");
    // A plain disarm in flight is refused and the motors keep turning...
    let (r, why) = command(hub, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]).await.unwrap();
    assert_eq!(r, m::MavResult::MAV_RESULT_DENIED);
    assert!(why.is_some_and(|w| w.contains("thrust not low")));
    assert!(s.esc_us().iter().all(|&p| p > idle[0] + 200));
    // ...a forced one stops them at once.
    let force = [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (r, _) = command(hub, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, force).await.unwrap();
    assert_eq!(r, m::MavResult::MAV_RESULT_ACCEPTED);
    s.after(Duration::from_millis(100)).await;
    assert_eq!(s.esc_us(), idle, "disarmed: the motors stop");
    s.after(Duration::from_millis(1500)).await;
    assert!(hub.held.get().is_none(), "the station stops streaming the setpoint into a disarmed vehicle");
    // A command the vehicle does not know is answered, not left to time out.
    let (r, _) = command(hub, m::MavCmd::MAV_CMD_DO_SET_HOME, [0.0; 7]).await.unwrap();
    assert_eq!(r, m::MavResult::MAV_RESULT_UNSUPPORTED);
}

#[tokio::test(start_paused = true)]
async fn a_record_takes_1000_samples_at_10_ms_of_the_vehicle_clock() {
    let s = InProcess::start("records").await;
    let records = Records::new(s.dir.clone(), "in-process".into(), "quad-plus".into()).unwrap();
    let req: RecordRequest = serde_json::from_str("{}").unwrap();
    let info = records.start(s.station.hub.clone(), req).await.unwrap();
    let id = info.id;
    let csv = s.dir.join(format!("{id}.csv"));
    for _ in 0..150 {
        if csv.exists() {
            break;
        }
        s.after(Duration::from_millis(100)).await;
    }
    let text = std::fs::read_to_string(&csv).expect("the record was stored");
    let rows = common::record::from_csv(&text).unwrap();
    assert_eq!(rows.len(), 1000);
    for w in rows.windows(2) {
        let dt = w[1].time_s - w[0].time_s;
        assert!((dt - 0.01).abs() < 1e-6, "samples 10 ms apart: {} then {}", w[0].time_s, w[1].time_s);
    }
    // Level and still: roll and pitch read about zero all through.
    assert!(rows.iter().all(|r| r.attitude_rad[0].abs() < 0.01 && r.attitude_rad[1].abs() < 0.01));
    let _ = std::fs::remove_dir_all(&s.dir);
}

//! `fc-sitl hil-plant`: the simulated plant for firmware in the loop.
//!
//! The firmware (on QEMU, or a board on a serial-to-TCP bridge) listens on a
//! TCP port that carries its UART. This command connects to it and, in
//! lockstep, sends the IMU of the plant as HIL_SENSOR, waits for the
//! firmware's HIL_ACTUATOR_CONTROLS of that sample, and integrates the plant
//! over the next 10 ms with those ESC commands. Everything else the firmware
//! sends goes to the UDP clients on `--listen` (learned from what they send,
//! as `fc-sitl run` does), and what they send goes to the firmware as it
//! came: a ground station links to the firmware here like to any vehicle,
//! and this port stands for the firmware's cable. With `--signing-key`, the
//! plant gives the firmware that key by SETUP_SIGNING at start, over the
//! UART, and signs its HIL_SENSOR frames.

use super::run::PlantArgs;
use super::scenario::Scenario;
use crate::board::{esc_commands, imu_reading};
use common::frame::{Euler, Quat};
use common::plant::Plant;
use common::record::RecordSample;
use common::signing::{Signing, SigningKey};
use fc::link::framer::{Decoder, MAX_FRAME_LEN, sign_frame};
use mavlink::dialects::common as m;
use mavlink::{MavHeader, MavlinkVersion, Message, MessageData};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

/// Options of `fc-sitl hil-plant`.
#[derive(Clone, Debug, clap::Args)]
pub struct HilPlantArgs {
    /// The firmware's UART as a TCP server (QEMU: -serial tcp:HOST:PORT,server=on).
    #[arg(long, value_name = "HOST:PORT")]
    pub firmware: SocketAddr,
    /// UDP address for ground stations.
    #[arg(long, default_value = "127.0.0.1:14560")]
    pub listen: SocketAddr,
    #[command(flatten)]
    pub plant: PlantArgs,
    /// Simulated seconds per wall second; 0 runs as fast as the firmware answers.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Keep trying to reach the firmware for this long at start [s].
    #[arg(long, default_value_t = 10.0)]
    pub connect_timeout_s: f64,
    /// A sample the firmware has not answered in this long is sent again [s].
    #[arg(long, default_value_t = 1.0)]
    pub resend_s: f64,
    /// Forget UDP clients silent for this long [s].
    #[arg(long, default_value_t = 10.0)]
    pub client_timeout_s: f64,
    /// MAVLink 2 signing key file, as gcs's `--signing-key` reads it: set
    /// on the firmware at start (SETUP_SIGNING), and HIL_SENSOR is signed.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<std::path::PathBuf>,
}

/// The plant's own MAVLink identity (a simulator component of the vehicle).
const PLANT_HEADER: MavHeader = MavHeader { system_id: 1, component_id: 51, sequence: 0 };

fn connect(addr: SocketAddr, timeout: Duration) -> Result<TcpStream, String> {
    let deadline = Instant::now() + timeout;
    loop {
        match TcpStream::connect_timeout(&addr, Duration::from_millis(500)) {
            Ok(s) => return Ok(s),
            Err(e) if Instant::now() >= deadline => return Err(format!("cannot reach the firmware at {addr}: {e}")),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

fn wall_timestamp() -> u64 {
    let us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    common::signing::timestamp_from_unix_us(us)
}

/// SETUP_SIGNING for the firmware (system 1, component 1).
fn setup_signing(key: &SigningKey, timestamp: u64) -> Vec<u8> {
    let msg = m::MavMessage::SETUP_SIGNING(m::SETUP_SIGNING_DATA {
        initial_timestamp: timestamp,
        target_system: 1,
        target_component: 1,
        secret_key: key.0,
    });
    let mut buf = Vec::with_capacity(64);
    mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, PLANT_HEADER, &msg).expect("a Vec takes any frame");
    buf
}

/// Sign a MAVLink 2 frame of the plant's.
fn signed(frame: &[u8], signing: &mut Signing<1>) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    out[..frame.len()].copy_from_slice(frame);
    signing.advance_to(wall_timestamp());
    let n = sign_frame(&mut out, frame.len(), 0, signing).expect("the plant's frames are MAVLink 2 of the dialect");
    out[..n].to_vec()
}

fn hil_sensor(plant: &Plant, time_us: u64, sequence: u8) -> Vec<u8> {
    let imu = imu_reading(plant);
    let [xacc, yacc, zacc] = imu.accel_frd_m_s2;
    let [xgyro, ygyro, zgyro] = imu.gyro_frd_rad_s;
    let msg = m::MavMessage::HIL_SENSOR(m::HIL_SENSOR_DATA {
        time_usec: time_us,
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        // Accelerometer and gyro: the only sensors the flight controller reads.
        fields_updated: m::HilSensorUpdatedFlags::from_bits_truncate(0x3F),
        ..Default::default()
    });
    let mut buf = Vec::with_capacity(80);
    mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, MavHeader { sequence, ..PLANT_HEADER }, &msg)
        .expect("a Vec takes any frame");
    buf
}

/// ESC pulses from HIL_ACTUATOR_CONTROLS' controls[0..4] = (pulse - 1000) / 1000.
fn pulses(controls: &[f32; 16]) -> [u16; 4] {
    core::array::from_fn(|i| (1000.0 + (controls[i].clamp(0.0, 1.0) * 1000.0).round()) as u16)
}

struct Client {
    addr: SocketAddr,
    last_seen: Instant,
}

pub fn run(args: &HilPlantArgs) -> Result<String, String> {
    if !(args.speed >= 0.0 && args.speed.is_finite()) {
        return Err("--speed must be >= 0 (0: as fast as the firmware answers)".into());
    }
    let plant = Plant::new(args.plant.truth()?, args.plant.config()?);
    let udp = UdpSocket::bind(args.listen).map_err(|e| format!("cannot listen on {}: {e}", args.listen))?;
    udp.set_nonblocking(true).map_err(|e| e.to_string())?;
    let signing = match &args.signing_key {
        Some(path) => Some(Signing::<1>::new(common::signing::load_key(path)?, wall_timestamp())),
        None => None,
    };
    let fw = connect(args.firmware, Duration::from_secs_f64(args.connect_timeout_s.max(0.0)))?;
    eprintln!(
        "fc-sitl: plant {} for the firmware at {}, ground stations on udp {}",
        args.plant.airframe,
        args.firmware,
        udp.local_addr().map_err(|e| e.to_string())?
    );
    let link = Lockstep {
        speed: args.speed,
        duration_s: args.duration_s,
        resend: Duration::from_secs_f64(args.resend_s.max(0.01)),
        client_timeout: Duration::from_secs_f64(args.client_timeout_s.max(0.1)),
    };
    let done = link.run(plant, fw, Some(udp), signing, None)?;
    Ok(format!(
        "fc-sitl: plant stopped at {:.2} s after {} samples in {:.2} s of wall time ({:.1}x real time), \
         {} resent, {} checksum errors from the firmware\n",
        done.time_s,
        done.samples,
        done.wall_s,
        done.time_s / done.wall_s.max(1e-9),
        done.resent,
        done.crc_errors
    ))
}

/// How the lockstep runs.
#[derive(Clone, Copy, Debug)]
pub struct Lockstep {
    /// Simulated seconds per wall second; 0: as fast as the firmware answers.
    pub speed: f64,
    pub duration_s: Option<f64>,
    pub resend: Duration,
    pub client_timeout: Duration,
}

/// What a lockstep run did.
#[derive(Clone, Debug)]
pub struct LockstepEnd {
    pub time_s: f64,
    pub samples: u64,
    pub wall_s: f64,
    pub resent: u64,
    pub crc_errors: u32,
    /// The pilot's record, when one flew.
    pub record: Vec<RecordSample>,
}

impl Lockstep {
    /// Run `plant` in lockstep with the firmware on `fw`, bridging ground
    /// stations on `udp`; a `pilot` flies a scenario on the firmware as a
    /// ground station would, and the run ends when it has its record.
    pub fn run(
        &self,
        mut plant: Plant,
        mut fw: TcpStream,
        udp: Option<UdpSocket>,
        mut signing: Option<Signing<1>>,
        mut pilot: Option<&mut Pilot>,
    ) -> Result<LockstepEnd, String> {
        let sample_us = (plant.airframe().sample_time_s * 1e6) as u64;
        fw.set_nodelay(true).map_err(|e| e.to_string())?;
        if let Some(s) = &signing {
            fw.write_all(&setup_signing(s.key(), s.timestamp())).map_err(|e| format!("firmware link lost: {e}"))?;
        }
        fw.set_read_timeout(Some(Duration::from_millis(1))).map_err(|e| e.to_string())?;
        let mut clients: Vec<Client> = Vec::new();
        let mut decoder = Decoder::default();
        let mut time_us: u64 = 0;
        let mut sequence: u8 = 0;
        let mut sent_at: Option<Instant> = None;
        let mut buf = [0u8; 4096];
        let mut samples: u64 = 0;
        let mut resent: u64 = 0;
        let start = Instant::now();
        loop {
            // Ground stations -> firmware.
            while let Some(udp) = &udp {
                match udp.recv_from(&mut buf) {
                    Ok((n, addr)) => {
                        match clients.iter_mut().find(|c| c.addr == addr) {
                            Some(c) => c.last_seen = Instant::now(),
                            None => clients.push(Client { addr, last_seen: Instant::now() }),
                        }
                        fw.write_all(&buf[..n]).map_err(|e| format!("firmware link lost: {e}"))?;
                    }
                    Err(_) => break,
                }
            }
            let now = Instant::now();
            clients.retain(|c| now.duration_since(c.last_seen) < self.client_timeout);
            // The sensors of this sample, once, and again if the answer is overdue.
            if sent_at.is_none_or(|t| now.duration_since(t) > self.resend) {
                if sent_at.is_some() {
                    resent += 1;
                } else if let Some(p) = pilot.as_deref_mut() {
                    for frame in p.frames(time_us, &plant)? {
                        fw.write_all(&frame).map_err(|e| format!("firmware link lost: {e}"))?;
                    }
                }
                let mut sensor = hil_sensor(&plant, time_us, sequence);
                if let Some(s) = &mut signing {
                    sensor = signed(&sensor, s);
                }
                fw.write_all(&sensor).map_err(|e| format!("firmware link lost: {e}"))?;
                sequence = sequence.wrapping_add(1);
                sent_at = Some(now);
            }
            // Firmware -> ground stations, and the actuator answer.
            let n = match fw.read(&mut buf) {
                Ok(0) => return Err(format!("the firmware closed its link after {samples} samples")),
                Ok(n) => n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => 0,
                Err(e) => return Err(format!("firmware link lost: {e}")),
            };
            let mut answered = None;
            decoder.push(&buf[..n], |f| {
                if f.message_id == m::HIL_ACTUATOR_CONTROLS_DATA::ID {
                    if let Ok(m::MavMessage::HIL_ACTUATOR_CONTROLS(a)) =
                        m::MavMessage::parse(f.version, f.message_id, f.payload)
                        && a.time_usec == time_us
                    {
                        answered = Some(pulses(&a.controls));
                    }
                    return;
                }
                if let Some(p) = pilot.as_deref_mut() {
                    p.observe(f.version, f.message_id, f.payload);
                }
                if let Some(udp) = &udp {
                    for c in &clients {
                        let _ = udp.send_to(f.raw, c.addr);
                    }
                }
            });
            let Some(pulses_us) = answered else { continue };
            plant.set_esc_commands(esc_commands(plant.airframe(), pulses_us));
            plant.run_sample();
            time_us += sample_us;
            samples += 1;
            sent_at = None;
            let pilot_done = pilot.as_deref().is_some_and(Pilot::done);
            if pilot_done || self.duration_s.is_some_and(|d| time_us as f64 * 1e-6 >= d) {
                break;
            }
            if self.speed > 0.0 {
                let due = start + Duration::from_secs_f64(time_us as f64 * 1e-6 / self.speed);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
            }
        }
        Ok(LockstepEnd {
            time_s: time_us as f64 * 1e-6,
            samples,
            wall_s: start.elapsed().as_secs_f64(),
            resent,
            crc_errors: decoder.stats().crc_errors,
            record: pilot.map(|p| std::mem::take(&mut p.record)).unwrap_or_default(),
        })
    }
}

/// A ground station inside the plant: it arms the firmware, takes off as
/// the FIL tests do (a third of the thrust for 1.5 s, then hover), lets it
/// settle, and flies a scenario's attitude setpoints by SET_ATTITUDE_TARGET,
/// recording the plant's true attitude each sample: the firmware's flight of
/// the scenario, beside `fc-sitl fly`'s.
#[derive(Clone, Debug)]
pub struct Pilot {
    scenario: Scenario,
    thrust_hover: f64,
    armed: bool,
    armed_at_us: Option<u64>,
    last_heartbeat_us: Option<u64>,
    last_arm_us: Option<u64>,
    record: Vec<RecordSample>,
    gave_up: Option<String>,
    sequence: u8,
}

/// Thrust of the climb clear of the ground, and how long.
const CLIMB: (f64, u64) = (0.33, 1_500_000);
/// Hover before the scenario's record starts [us].
const SETTLE_US: u64 = 1_500_000;
/// The firmware must arm within this much simulated time [us].
const ARM_TIMEOUT_US: u64 = 20_000_000;
/// The pilot's MAVLink identity: a ground station.
const PILOT_HEADER: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

impl Pilot {
    pub fn new(scenario: Scenario, thrust_hover: f64) -> Result<Self, String> {
        scenario.validate()?;
        Ok(Self {
            scenario,
            thrust_hover,
            armed: false,
            armed_at_us: None,
            last_heartbeat_us: None,
            last_arm_us: None,
            record: Vec::new(),
            gave_up: None,
            sequence: 0,
        })
    }

    pub fn done(&self) -> bool {
        self.record.len() >= self.scenario.samples || self.gave_up.is_some()
    }

    /// Why the flight did not happen, if it did not.
    pub fn failure(&self) -> Option<&str> {
        self.gave_up.as_deref()
    }

    fn frame(&mut self, msg: &m::MavMessage) -> Vec<u8> {
        let mut buf = Vec::with_capacity(64);
        let header = MavHeader { sequence: self.sequence, ..PILOT_HEADER };
        self.sequence = self.sequence.wrapping_add(1);
        mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg).expect("a Vec takes any frame");
        buf
    }

    /// The firmware's HEARTBEAT says whether it is armed.
    fn observe(&mut self, version: MavlinkVersion, id: u32, payload: &[u8]) {
        if id == m::HEARTBEAT_DATA::ID
            && let Ok(m::MavMessage::HEARTBEAT(h)) = m::MavMessage::parse(version, id, payload)
        {
            self.armed = h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        }
    }

    /// What to send the firmware before the sample at `time_us` (and the
    /// record of the sample before, from `plant`).
    fn frames(&mut self, time_us: u64, plant: &Plant) -> Result<Vec<Vec<u8>>, String> {
        let mut out = Vec::new();
        if self.last_heartbeat_us.is_none_or(|t| time_us >= t + 1_000_000) {
            out.push(self.frame(&m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
                mavtype: m::MavType::MAV_TYPE_GCS,
                autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
                mavlink_version: 3,
                ..Default::default()
            })));
            self.last_heartbeat_us = Some(time_us);
        }
        let Some(armed_at) = self.armed_at_us else {
            if self.armed {
                self.armed_at_us = Some(time_us);
            } else if time_us > ARM_TIMEOUT_US {
                self.gave_up = Some(format!("the firmware did not arm within {} s", ARM_TIMEOUT_US / 1_000_000));
            } else if self.last_arm_us.is_none_or(|t| time_us >= t + 500_000) {
                out.push(self.frame(&m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
                    target_system: 1,
                    target_component: 1,
                    command: m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    param1: 1.0,
                    ..Default::default()
                })));
                self.last_arm_us = Some(time_us);
            }
            return Ok(out);
        };
        if !self.armed {
            self.gave_up = Some(format!("the firmware disarmed at {:.2} s", time_us as f64 * 1e-6));
            return Ok(out);
        }
        let since = time_us - armed_at;
        let record_from = CLIMB.1 + SETTLE_US;
        let (euler, thrust) = if since < CLIMB.1 {
            ([0.0; 3], CLIMB.0)
        } else if since < record_from {
            ([0.0; 3], self.thrust_hover)
        } else {
            let t = (since - record_from) as f64 * 1e-6;
            let truth = plant.state();
            let e = truth.attitude.to_euler();
            let attitude = [e.roll_rad, e.pitch_rad, e.yaw_rad];
            let setpoint = self.scenario.reference_rad(t);
            self.record.push(RecordSample {
                time_s: t,
                setpoint_rad: setpoint,
                attitude_rad: attitude,
                rate_setpoint_frd_rad_s: [0.0; 3],
                rate_frd_rad_s: truth.rate_frd_rad_s,
                control: [f64::NAN; 3],
                thrust: self.thrust_hover,
                esc_pulse_us: [f64::NAN; 4],
                true_attitude_rad: attitude,
                accel_frd_m_s2: [f64::NAN; 3],
            });
            (setpoint, self.thrust_hover)
        };
        let q = Quat::from_euler(Euler { roll_rad: euler[0], pitch_rad: euler[1], yaw_rad: euler[2] }).to_array();
        out.push(self.frame(&m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: (time_us / 1000) as u32,
            target_system: 1,
            target_component: 1,
            // Attitude and thrust; the body rates are not set.
            type_mask: m::AttitudeTargetTypemask::from_bits_truncate(0x07),
            q: q.map(|v| v as f32),
            thrust: thrust as f32,
            ..Default::default()
        })));
        Ok(out)
    }
}

/// QEMU's machine for the firmware in the loop.
pub const QEMU_MACHINE: &str = "mps2-an385";

/// QEMU, stopped when dropped.
struct Qemu(std::process::Child);

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Fly `scenario` on `firmware` (an ELF for QEMU's mps2-an385, `cargo
/// fw-qemu`) with the plant of `af` in lockstep, as fast as the firmware
/// answers: QEMU runs with `-icount shift=0` (one instruction per virtual
/// nanosecond), the [`Pilot`] takes off and flies the scenario. Returns the
/// scenario's record (the plant's true attitude).
pub fn fly_firmware(
    firmware: &std::path::Path,
    af: common::airframe::Airframe,
    scenario: &Scenario,
    thrust_hover: f64,
) -> Result<Vec<RecordSample>, String> {
    if !firmware.is_file() {
        return Err(format!("--firmware {}: no such file (cargo fw-qemu builds it)", firmware.display()));
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| format!("no free TCP port on 127.0.0.1: {e}"))?
        .port();
    let child = std::process::Command::new("qemu-system-arm")
        .args(["-M", QEMU_MACHINE, "-nographic", "-monitor", "none", "-icount", "shift=0", "-kernel"])
        .arg(firmware)
        .args(["-serial", &format!("tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on")])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start qemu-system-arm (Debian: apt-get install qemu-system-arm): {e}"))?;
    let _qemu = Qemu(child);
    let fw = connect(SocketAddr::from(([127, 0, 0, 1], port)), Duration::from_secs(20))?;
    let cfg = common::plant::PlantConfig {
        imu: common::plant::ImuSpec { noisy: scenario.sensor_noise, ..Default::default() },
        seed: scenario.seed,
        ..Default::default()
    };
    let plant = Plant::new(af, cfg);
    let mut pilot = Pilot::new(scenario.clone(), thrust_hover)?;
    let lockstep = Lockstep {
        speed: 0.0,
        // Boot, alignment, arming, take-off and the record, with room to spare.
        duration_s: Some(60.0 + scenario.samples as f64 * af.sample_time_s),
        resend: Duration::from_secs(1),
        client_timeout: Duration::from_secs(10),
    };
    let end = lockstep.run(plant, fw, None, None, Some(&mut pilot))?;
    if let Some(why) = pilot.failure() {
        return Err(format!("the firmware's flight of {}: {why}", scenario.name));
    }
    if end.record.len() < scenario.samples {
        return Err(format!(
            "the firmware's flight of {} ended after {} of {} samples",
            scenario.name,
            end.record.len(),
            scenario.samples
        ));
    }
    Ok(end.record)
}

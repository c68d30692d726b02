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
use crate::board::{esc_commands, imu_reading};
use common::plant::Plant;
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
    let af = args.plant.airframe()?;
    let sample_us = (af.sample_time_s * 1e6) as u64;
    let mut plant = Plant::new(af, args.plant.config()?);
    let udp = UdpSocket::bind(args.listen).map_err(|e| format!("cannot listen on {}: {e}", args.listen))?;
    udp.set_nonblocking(true).map_err(|e| e.to_string())?;
    let mut signing = match &args.signing_key {
        Some(path) => Some(Signing::<1>::new(common::signing::load_key(path)?, wall_timestamp())),
        None => None,
    };
    let mut fw = connect(args.firmware, Duration::from_secs_f64(args.connect_timeout_s.max(0.0)))?;
    fw.set_nodelay(true).map_err(|e| e.to_string())?;
    if let Some(s) = &signing {
        fw.write_all(&setup_signing(s.key(), s.timestamp())).map_err(|e| format!("firmware link lost: {e}"))?;
    }
    fw.set_read_timeout(Some(Duration::from_millis(1))).map_err(|e| e.to_string())?;
    eprintln!(
        "fc-sitl: plant {} for the firmware at {}, ground stations on udp {}",
        args.plant.airframe,
        args.firmware,
        udp.local_addr().map_err(|e| e.to_string())?
    );
    let resend = Duration::from_secs_f64(args.resend_s.max(0.01));
    let client_timeout = Duration::from_secs_f64(args.client_timeout_s.max(0.1));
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
        loop {
            match udp.recv_from(&mut buf) {
                Ok((n, addr)) => {
                    match clients.iter_mut().find(|c| c.addr == addr) {
                        Some(c) => c.last_seen = Instant::now(),
                        None => clients.push(Client { addr, last_seen: Instant::now() }),
                    }
                    fw.write_all(&buf[..n]).map_err(|e| format!("firmware link lost: {e}"))?;
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => break,
            }
        }
        let now = Instant::now();
        clients.retain(|c| now.duration_since(c.last_seen) < client_timeout);
        // The sensors of this sample, once, and again if the answer is overdue.
        if sent_at.is_none_or(|t| now.duration_since(t) > resend) {
            if sent_at.is_some() {
                resent += 1;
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
            for c in &clients {
                let _ = udp.send_to(f.raw, c.addr);
            }
        });
        let Some(pulses_us) = answered else { continue };
        plant.set_esc_commands(esc_commands(plant.airframe(), pulses_us));
        plant.run_sample();
        time_us += sample_us;
        samples += 1;
        sent_at = None;
        if let Some(d) = args.duration_s
            && time_us as f64 * 1e-6 >= d
        {
            break;
        }
        if args.speed > 0.0 {
            let due = start + Duration::from_secs_f64(time_us as f64 * 1e-6 / args.speed);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    Ok(format!(
        "fc-sitl: plant stopped at {:.2} s after {samples} samples in {wall:.2} s of wall time ({:.1}x real time), \
         {resent} resent, {} checksum errors from the firmware\n",
        time_us as f64 * 1e-6,
        time_us as f64 * 1e-6 / wall.max(1e-9),
        decoder.stats().crc_errors
    ))
}

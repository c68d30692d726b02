//! A stateful `Vehicle` (the "+" quad, default parameters): bytes in, steps,
//! messages out.
//!
//! Input: a start byte (bit 0: a vehicle already aligned after 1.5 s level
//! on the ground, else one just built; bit 1: booted from up to 15
//! parameters set over the defaults, as the firmware boots from its stored
//! image, else from the defaults), then operations until the input ends:
//!
//! - raw bytes to `receive` (or to `receive_on` with a second link's
//!   decoder);
//! - MAVLink frames with good CRCs, built by the mavlink crate from fuzz
//!   fields (GCS heartbeat, COMMAND_LONG / COMMAND_INT, SET_ATTITUDE_TARGET,
//!   MANUAL_CONTROL, RC_CHANNELS_OVERRIDE, PARAM_SET, PARAM_REQUEST_LIST,
//!   PARAM_REQUEST_READ) or of a listed id with a raw payload, repeated in
//!   one `receive` (up to 128 times for the stick-rate messages, 4 for the
//!   rest);
//! - steps of 10 ms with a level IMU (up to 500 at once), or with a fuzz IMU
//!   reading within the MPU-6050's ranges or a failed read; or with sticks
//!   at the sample rate (the receiver's frames, or RC_CHANNELS_OVERRIDE or
//!   MANUAL_CONTROL received before each sample); at most 200 per input;
//! - a jump of the clock (link loss);
//! - `pop` + `encode` of everything queued;
//! - `take_param_image` and loading it back.
//!
//! Checked after each operation: no panic; every step's outputs finite, ESC
//! pulses within 1000..=2000 (1000 disarmed), rotor thrusts within the
//! airframe's; the estimate, setpoint and control inputs finite; every
//! parameter finite, in range and of its type, and the set consistent
//! (`check_consistency`); the vehicle arms only by an ARM_DISARM command in
//! the same `receive`, or by the RC stick gesture no sooner than 1 s of
//! vehicle time after the first RC frame, and only when aligned; the frames
//! the vehicle counts are those its decoders' twins decode, and `rx_stats`
//! is the sum of both links' counts; every queued message encodes to one
//! frame that decodes and re-checks (and that the mavlink crate parses,
//! where its fields are the vehicle's own); STATUSTEXT is valid UTF-8; the
//! stored parameter image loads back to the same parameters.

use super::{Bytes, SPECIAL_F32};
use common::airframe::Airframe;
use common::param::{PARAMS, ParamId, ParamSet, check_consistency};
use fc::core::StepInput;
use fc::hal::{ImuReading, RcFrame, SensorFault};
use fc::link::MavlinkVersion;
use fc::link::framer::{Decoder, MAX_FRAME_LEN, crc_extra, encode_frame};
use fc::link::inbound::{Inbound, decode};
use fc::link::outbound::{Encoder, Outbound};
use fc::mixer::Outputs;
use fc::vehicle::Vehicle;
use mavlink::dialects::common as m;
use mavlink::{Message, MessageData};
use std::sync::OnceLock;

const STEP_US: u64 = 10_000;
const G: f32 = 9.80665;
/// Bounds per input, so that one input runs in about a millisecond (the
/// clock jump reaches the long timeouts without the steps between).
const MAX_STEPS: usize = 200;
const MAX_RX_BYTES: usize = 8 * 1024;
const MAX_STORES: usize = 2;
/// The stick gesture holds for a second (less the float sum's rounding).
const GESTURE_MIN_US: u64 = 990_000;

const LEVEL: ImuReading = ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -G] };

/// The vehicle just built, and the same after 150 level samples (aligned),
/// built once: each input starts from a copy.
fn prototype(aligned: bool) -> (Vehicle, u64) {
    static FRESH: OnceLock<Vehicle> = OnceLock::new();
    static ALIGNED: OnceLock<(Vehicle, u64)> = OnceLock::new();
    let fresh = FRESH.get_or_init(|| {
        Vehicle::new(&Airframe::quad_plus(), ParamSet::default(), Default::default()).expect("default vehicle")
    });
    if !aligned {
        return (fresh.clone(), 0);
    }
    ALIGNED
        .get_or_init(|| {
            let mut v = fresh.clone();
            let mut t = 0;
            for _ in 0..150 {
                v.step(&StepInput { time_us: t, imu: Ok(LEVEL), rc: None, battery_pin_v: None });
                t += STEP_US;
            }
            while v.pop().is_some() {}
            assert!(v.core().telemetry().aligned, "150 level samples align the estimator");
            (v, t)
        })
        .clone()
}

/// A vehicle booted as the firmware boots it, from parameters that passed
/// the loader's checks one by one (in range, of their type), over the
/// defaults: built, or (its design refused) built from the defaults.
fn booted(b: &mut Bytes<'_>, aligned: bool) -> (Vehicle, u64) {
    let mut ps = ParamSet::default();
    for _ in 0..b.u8() % 16 {
        let id = ParamId(b.u8() as usize % PARAMS.len());
        let meta = &PARAMS[id.0];
        let value = match b.u8() % 4 {
            0 => meta.min,
            1 => meta.max,
            2 => meta.min + (meta.max - meta.min) * (b.u8() as f32 / 255.0),
            _ => (meta.min + (meta.max - meta.min) * (b.u8() as f32 / 255.0)).round(),
        };
        let _ = ps.set(id, value);
    }
    if super::known("dot-overflow") && matches!(ps.i32(common::param::CTRL_TYPE), 1 | 2) {
        return prototype(aligned);
    }
    let af = Airframe::quad_plus();
    let mut v = match Vehicle::new(&af, ps, Default::default()) {
        Ok(v) => v,
        Err(_) => return prototype(aligned),
    };
    let mut t = 0;
    if aligned {
        for _ in 0..150 {
            v.step(&StepInput { time_us: t, imu: Ok(LEVEL), rc: None, battery_pin_v: None });
            t += STEP_US;
        }
        while v.pop().is_some() {}
    }
    (v, t)
}

/// The harness's state beside the vehicle.
struct Run {
    v: Vehicle,
    now_us: u64,
    /// Decode what the vehicle's decoders decode (the same pushes): its own
    /// link's, and a second link's (`receive_on`, as SITL has per client).
    shadow: Decoder,
    link2: Decoder,
    shadow2: Decoder,
    first_rc_us: Option<u64>,
    steps: usize,
    rx_bytes: usize,
    stores: usize,
    seq: u8,
    encoder: Encoder,
    af: Airframe,
}

pub fn check(data: &[u8]) {
    let mut b = Bytes::new(data);
    let start = b.u8();
    let (v, now_us) = if start & 2 == 0 { prototype(start & 1 != 0) } else { booted(&mut b, start & 1 != 0) };
    let mut run = Run {
        v,
        now_us,
        shadow: Decoder::default(),
        link2: Decoder::default(),
        shadow2: Decoder::default(),
        first_rc_us: None,
        steps: 0,
        rx_bytes: 0,
        stores: 0,
        seq: 0,
        encoder: Encoder::default(),
        af: Airframe::quad_plus(),
    };
    run.check_state();
    while !b.is_empty() {
        let was_armed = run.v.core().armed();
        let mut arm_command = false;
        let op = b.u8();
        // Bytes go to the board's link, or (bit 7) to a second link.
        let link2 = op & 0x80 != 0;
        match op % 8 {
            0 => {
                let n = b.u8() as usize;
                let bytes = b.take(n).to_vec();
                arm_command = run.receive(&bytes, link2);
            }
            1 | 2 => {
                let bytes = run.frames(&mut b);
                arm_command = run.receive(&bytes, link2);
            }
            3 => {
                let n = 1 + 2 * b.u8() as usize;
                run.steps(n.min(500), |_| Ok(LEVEL), |_| None);
            }
            4 => {
                let n = 1 + (b.u8() % 16) as usize;
                let imu = fuzz_imu(&mut b);
                run.steps(n, |_| imu, |_| None);
            }
            5 => {
                // Sticks at the sample rate: the receiver's frames, or
                // RC_CHANNELS_OVERRIDE or MANUAL_CONTROL received before each sample.
                let n = 1 + b.u8() as usize;
                let mode = b.u8() % 3;
                let pulses_us = core::array::from_fn(|_| pulse(&mut b));
                if mode == 0 {
                    run.steps(n, |_| Ok(LEVEL), |_| Some(RcFrame { pulses_us }));
                } else {
                    for _ in 0..n {
                        if run.steps == MAX_STEPS {
                            break;
                        }
                        let bytes = run.sticks(mode == 2, pulses_us);
                        arm_command |= run.receive(&bytes, link2);
                        run.steps(1, |_| Ok(LEVEL), |_| None);
                    }
                }
            }
            6 => match b.u8() % 3 {
                0 => run.now_us += b.u8() as u64 * 100_000,
                1 => run.store(),
                _ => {}
            },
            _ => run.drain(b.u8()),
        }
        run.check_state();
        if super::tracing() {
            let t = run.v.core().telemetry();
            eprintln!(
                "t={} us steps={} armed={} aligned={} source={:?} failsafe={:?} thrust={}",
                run.now_us,
                run.steps,
                run.v.core().armed(),
                t.aligned,
                t.source,
                t.failsafe,
                t.setpoint.thrust
            );
        }
        if !was_armed && run.v.core().armed() && !arm_command {
            let since = run.first_rc_us.map(|t| run.now_us.saturating_sub(t));
            let ok = since.is_some_and(|us| us >= GESTURE_MIN_US);
            if !super::known("gesture") {
                assert!(ok, "armed without an ARM_DISARM command, {since:?} us after the first RC frame");
            }
        }
    }
    run.drain(0);
}

/// An IMU read: a failure, special values, or values within the sensor's
/// ranges (2000 deg/s, 16 g).
fn fuzz_imu(b: &mut Bytes<'_>) -> Result<ImuReading, SensorFault> {
    match b.u8() % 4 {
        0 => Err([SensorFault::Timeout, SensorFault::WrongDevice, SensorFault::Stale][b.u8() as usize % 3]),
        1 => {
            let mut r = LEVEL;
            let k = b.u8() as usize % 6;
            let x = b.pick(&SPECIAL_F32, Bytes::f32);
            if k < 3 {
                r.gyro_frd_rad_s[k] = x
            } else {
                r.accel_frd_m_s2[k - 3] = x
            }
            Ok(r)
        }
        _ => {
            let mut f = |max: f32| {
                let x = b.f32();
                if x.is_finite() { x.clamp(-max, max) } else { x }
            };
            Ok(ImuReading {
                gyro_frd_rad_s: [f(34.9), f(34.9), f(34.9)],
                accel_frd_m_s2: [f(156.9), f(156.9), f(156.9)],
            })
        }
    }
}

fn pulse(b: &mut Bytes<'_>) -> u16 {
    b.pick(&[1000, 1500, 2000, 0, 900, 2100, 799, 800, 2200, 2201, 1050, 1950, u16::MAX], Bytes::u16)
}

fn f32_or(b: &mut Bytes<'_>, common: &[f32]) -> f32 {
    if b.u8() & 1 == 0 { b.pick(common, Bytes::f32) } else { b.pick(&SPECIAL_F32, Bytes::f32) }
}

impl Run {
    /// Feed `bytes`; returns whether they held an ARM command the vehicle reads.
    fn receive(&mut self, bytes: &[u8], link2: bool) -> bool {
        if self.rx_bytes + bytes.len() > MAX_RX_BYTES {
            return false;
        }
        self.rx_bytes += bytes.len();
        let mut frames = 0;
        let mut arm = false;
        let mut rc = false;
        // The vehicle pulls frames from all the bytes at once: the same as one push.
        let shadow = if link2 { &mut self.shadow2 } else { &mut self.shadow };
        let mut probe = shadow.clone();
        let mut lqr_param = false;
        probe.push(bytes, |f| {
            frames += 1;
            match decode(&f) {
                Inbound::ParamSet { name, .. } => {
                    let id = common::param::find_bytes(&name);
                    lqr_param |= id.is_some_and(|id| id == common::param::CTRL_TYPE || PARAMS[id.0].group == "lqr");
                }
                Inbound::Command { target, command: 400, params, .. } if target.includes(1, 1) && params[0] == 1.0 => {
                    arm = true
                }
                Inbound::RcChannelsOverride { target, .. } if target.includes(1, 1) => rc = true,
                _ => {}
            }
        });
        // Known while open (VETOR_FUZZ_KNOWN=dot-overflow): designing the LQR
        // laws can overflow in `common::dot` (debug builds panic); such bytes
        // are not fed.
        if lqr_param && super::known("dot-overflow") {
            return false;
        }
        *shadow = probe;
        if rc && self.first_rc_us.is_none() {
            self.first_rc_us = Some(self.now_us);
        }
        let info = match link2 {
            false => self.v.receive(self.now_us, bytes),
            true => self.v.receive_on(&mut self.link2, self.now_us, bytes),
        };
        assert_eq!(info.frames, frames, "the vehicle decoded other frames than the same decoder did");
        let mut both = self.shadow.stats();
        both.add(&self.shadow2.stats());
        assert_eq!(self.v.rx_stats(), both, "the vehicle's link counters are not its decoders' sum");
        arm
    }

    fn steps(
        &mut self,
        n: usize,
        mut imu: impl FnMut(usize) -> Result<ImuReading, SensorFault>,
        mut rc: impl FnMut(usize) -> Option<RcFrame>,
    ) {
        for k in 0..n {
            if self.steps == MAX_STEPS {
                return;
            }
            self.steps += 1;
            let input = StepInput { time_us: self.now_us, imu: imu(k), rc: rc(k), battery_pin_v: None };
            if input.rc.is_some() && self.first_rc_us.is_none() {
                self.first_rc_us = Some(self.now_us);
            }
            let was_armed = self.v.core().armed();
            let out = self.v.step(&input);
            self.check_outputs(&out);
            // In a step the vehicle arms only by the gesture (from the
            // receiver's frames or RC_CHANNELS_OVERRIDE taken at the sample).
            if !was_armed && self.v.core().armed() {
                let since = self.first_rc_us.map(|t| self.now_us - t);
                assert!(
                    since.is_some_and(|us| us >= GESTURE_MIN_US),
                    "armed in a step, {since:?} us after the first RC frame"
                );
            }
            self.now_us += STEP_US;
        }
    }

    fn check_outputs(&self, out: &Outputs) {
        let armed = self.v.core().armed();
        let (lo, hi) = (self.af.rotor_thrust_min_n as f32, self.af.rotor_thrust_max_n as f32);
        for i in 0..4 {
            let p = out.esc_pulse_us[i];
            assert!((1000..=2000).contains(&p), "ESC {i}: {p} us");
            assert!(armed || p == 1000, "ESC {i}: {p} us while disarmed");
            let s = out.servo_pulse_us[i];
            assert!(s == 0 || (1000..=2000).contains(&s), "servo {i}: {s} us");
            let f = out.rotor_thrust_n[i];
            assert!(f.is_finite() && f >= lo - 1e-3 && f <= hi + 1e-3, "rotor {i}: {f} N");
        }
    }

    fn check_state(&self) {
        let t = self.v.core().telemetry();
        let e = &t.estimate;
        let finite = |xs: &[f32]| xs.iter().all(|x| x.is_finite());
        assert!(finite(&e.attitude.to_array()), "{e:?}");
        assert!(!t.aligned || (e.attitude.norm() - 1.0).abs() < 1e-3, "attitude not a unit quaternion: {e:?}");
        assert!(finite(&[e.euler.roll_rad, e.euler.pitch_rad, e.euler.yaw_rad]), "{e:?}");
        assert!(finite(&e.rate_frd_rad_s), "{e:?}");
        assert!(finite(&t.setpoint.euler_rad) && finite(&t.setpoint.rate_frd_rad_s), "{:?}", t.setpoint);
        assert!(t.setpoint.thrust.is_finite() && (0.0..=1.0).contains(&t.setpoint.thrust), "{:?}", t.setpoint);
        assert!(finite(&t.control), "control inputs {:?}", t.control);
        assert!(!self.v.core().armed() || t.aligned, "armed before the estimator aligned");
        super::param_image::check_set(self.v.params());
        if let Err(e) = check_consistency(self.v.params()) {
            panic!("the vehicle's parameters are inconsistent: {e}");
        }
    }

    /// One frame of sticks: RC_CHANNELS_OVERRIDE with `pulses_us`, or the
    /// same as MANUAL_CONTROL (x pitch, y roll, z throttle, r yaw).
    fn sticks(&mut self, manual: bool, pulses_us: [u16; 6]) -> Vec<u8> {
        let mut buf = [0u8; 255];
        let (id, n) = if manual {
            let s = |p: u16| ((p as i32 - 1500) * 2).clamp(-1000, 1000) as i16;
            let d = m::MANUAL_CONTROL_DATA {
                x: s(pulses_us[1]),
                y: s(pulses_us[0]),
                z: (pulses_us[2] as i32 - 1000).clamp(0, 1000) as i16,
                r: s(pulses_us[3]),
                target: 1,
                ..m::MANUAL_CONTROL_DATA::DEFAULT
            };
            (m::MANUAL_CONTROL_DATA::ID, d.ser(MavlinkVersion::V2, &mut buf))
        } else {
            let d = m::RC_CHANNELS_OVERRIDE_DATA {
                chan1_raw: pulses_us[0],
                chan2_raw: pulses_us[1],
                chan3_raw: pulses_us[2],
                chan4_raw: pulses_us[3],
                chan5_raw: pulses_us[4],
                chan6_raw: pulses_us[5],
                target_system: 1,
                target_component: 1,
                ..m::RC_CHANNELS_OVERRIDE_DATA::DEFAULT
            };
            (m::RC_CHANNELS_OVERRIDE_DATA::ID, d.ser(MavlinkVersion::V2, &mut buf))
        };
        let mut out = [0u8; MAX_FRAME_LEN];
        let extra = crc_extra(id).unwrap_or(0);
        let len = encode_frame(&mut out, MavlinkVersion::V2, self.seq, 255, 190, id, extra, &buf[..n]).unwrap_or(0);
        self.seq = self.seq.wrapping_add(1);
        out[..len].to_vec()
    }

    /// Frames of one message, repeated.
    fn frames(&mut self, b: &mut Bytes<'_>) -> Vec<u8> {
        let flags = b.u8();
        let version = if flags & 1 != 0 { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
        let repeat = if flags & 0x80 != 0 { 1 + (b.u8() % 128) as usize } else { 1 };
        let (id, payload) = message(b, version);
        // Floods of the messages that arrive at stick rate; a few of the
        // rest (each PARAM_SET designs a controller: a flood only costs time).
        let cheap = [
            m::HEARTBEAT_DATA::ID,
            m::MANUAL_CONTROL_DATA::ID,
            m::RC_CHANNELS_OVERRIDE_DATA::ID,
            m::SET_ATTITUDE_TARGET_DATA::ID,
        ];
        let repeat = if cheap.contains(&id) { repeat } else { repeat.min(4) };
        let (sys, comp) = if flags & 2 != 0 { (b.u8(), b.u8()) } else { (255, 190) };
        let extra = crc_extra(id).unwrap_or(0);
        let mut bytes = Vec::new();
        let mut out = [0u8; MAX_FRAME_LEN];
        for _ in 0..repeat {
            if let Some(n) = encode_frame(&mut out, version, self.seq, sys, comp, id, extra, &payload) {
                bytes.extend_from_slice(&out[..n]);
            }
            self.seq = self.seq.wrapping_add(1);
        }
        bytes
    }

    fn store(&mut self) {
        if self.stores == MAX_STORES {
            return;
        }
        self.stores += 1;
        let mut buf = [0u8; fc::vehicle::IMAGE_LEN];
        let n = self.v.take_param_image(&mut buf).expect("the image fits IMAGE_LEN");
        assert!(!self.v.store_pending());
        let mut back = ParamSet::default();
        assert_eq!(back.decode(&buf[..n]), Some(PARAMS.len()));
        assert_eq!(&back, self.v.params(), "the stored image loads other values");
    }

    /// Pop and encode every queued message.
    fn drain(&mut self, how: u8) {
        self.encoder.version = if how & 1 != 0 { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
        while let Some(msg) = self.v.pop() {
            let mut out = [0u8; MAX_FRAME_LEN];
            let Some(n) = self.v.encode(&msg, &mut self.encoder, &mut out) else {
                continue;
            };
            let mut d = Decoder::default();
            let mut got = Vec::new();
            d.push(&out[..n], |f| {
                super::decoder::recheck(&f);
                got.push(f.raw.to_vec());
                if f.raw == &out[..n] {
                    check_message(&msg, f.version, f.message_id, f.payload);
                }
            });
            // The decoder takes the candidate that ends first (nothing is
            // held behind a truncated frame): when the payload holds a whole
            // valid frame, that inner frame comes out instead, and only then.
            let inner = super::decoder::nests_a_frame(&out[..n]);
            if inner {
                assert!(
                    !got.is_empty() && got.iter().all(|g| g.len() < n),
                    "{msg:?}: a frame inside; decoded {got:02x?}"
                );
            } else {
                assert_eq!(got, [out[..n].to_vec()], "{msg:?} encoded as {n} bytes decodes to other frames");
            }
        }
    }
}

/// An outbound message as the mavlink crate reads it.
fn check_message(msg: &Outbound, version: MavlinkVersion, id: u32, payload: &[u8]) {
    if let Outbound::StatusText { .. } = msg {
        let d = m::STATUSTEXT_DATA::deser(version, payload).expect("STATUSTEXT parses");
        let end = d.text.iter().position(|&c| c == 0).unwrap_or(d.text.len());
        if !super::known("statustext-utf8") {
            assert!(core::str::from_utf8(&d.text[..end]).is_ok(), "STATUSTEXT not UTF-8: {:?}", &d.text[..end]);
        }
    }
    // These echo fields of what was received (a command or mission type
    // outside the dialect is answered, as it should be).
    if matches!(msg, Outbound::CommandAck { .. } | Outbound::MissionCount { .. }) {
        return;
    }
    if let Err(e) = m::MavMessage::parse(version, id, payload) {
        panic!("{msg:?}: the mavlink crate does not parse it: {e:?}");
    }
}

/// One message's id and payload from fuzz input.
fn message(b: &mut Bytes<'_>, version: MavlinkVersion) -> (u32, Vec<u8>) {
    let mut buf = [0u8; 255];
    let target = |b: &mut Bytes<'_>| match b.u8() % 4 {
        0 | 1 => (1, 1),
        2 => (0, 0),
        _ => (b.u8(), b.u8()),
    };
    let mut ser = |d: &dyn Fn(&mut [u8]) -> usize| {
        let n = d(&mut buf);
        buf[..n].to_vec()
    };
    match b.u8() % 12 {
        0 => {
            let d = m::HEARTBEAT_DATA {
                mavtype: if b.u8().is_multiple_of(4) {
                    m::MavType::MAV_TYPE_QUADROTOR
                } else {
                    m::MavType::MAV_TYPE_GCS
                },
                ..m::HEARTBEAT_DATA::DEFAULT
            };
            (m::HEARTBEAT_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        1 | 2 => {
            // ARM_DISARM (arm, disarm, force), or another command.
            use m::MavCmd as C;
            let commands = [
                C::MAV_CMD_COMPONENT_ARM_DISARM,
                C::MAV_CMD_COMPONENT_ARM_DISARM,
                C::MAV_CMD_SET_MESSAGE_INTERVAL,
                C::MAV_CMD_GET_MESSAGE_INTERVAL,
                C::MAV_CMD_REQUEST_MESSAGE,
                C::MAV_CMD_REQUEST_PROTOCOL_VERSION,
                C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                C::MAV_CMD_NAV_TAKEOFF,
            ];
            let command = commands[b.u8() as usize % commands.len()];
            let p = [0.0, 1.0, 21196.0, 22.0, 30.0, 31.0, 148.0, 300.0, -1.0, 10_000.0, 5.0, 46.0, 47.0];
            let params: [f32; 7] = core::array::from_fn(|_| f32_or(b, &p));
            let (ts, tc) = target(b);
            if b.u8() & 1 == 0 {
                let d = m::COMMAND_LONG_DATA {
                    param1: params[0],
                    param2: params[1],
                    param3: params[2],
                    param4: params[3],
                    param5: params[4],
                    param6: params[5],
                    param7: params[6],
                    command,
                    target_system: ts,
                    target_component: tc,
                    confirmation: 0,
                };
                (m::COMMAND_LONG_DATA::ID, ser(&|o| d.ser(version, o)))
            } else {
                let d = m::COMMAND_INT_DATA {
                    param1: params[0],
                    param2: params[1],
                    param3: params[2],
                    param4: params[3],
                    x: b.u32() as i32,
                    y: b.u32() as i32,
                    z: params[6],
                    command,
                    target_system: ts,
                    target_component: tc,
                    ..m::COMMAND_INT_DATA::DEFAULT
                };
                (m::COMMAND_INT_DATA::ID, ser(&|o| d.ser(version, o)))
            }
        }
        3 => {
            let c = [0.0, 1.0, -1.0, 0.5, core::f32::consts::FRAC_1_SQRT_2, 0.3, 0.2749, 0.1, 2.0];
            let q = match b.u8() % 3 {
                0 => [1.0, 0.0, 0.0, 0.0],
                _ => core::array::from_fn(|_| f32_or(b, &c)),
            };
            let (ts, tc) = target(b);
            let d = m::SET_ATTITUDE_TARGET_DATA {
                q,
                body_roll_rate: f32_or(b, &c),
                body_pitch_rate: f32_or(b, &c),
                body_yaw_rate: f32_or(b, &c),
                thrust: f32_or(b, &c),
                target_system: ts,
                target_component: tc,
                type_mask: m::AttitudeTargetTypemask::from_bits_truncate(b.u8()),
                ..m::SET_ATTITUDE_TARGET_DATA::DEFAULT
            };
            (m::SET_ATTITUDE_TARGET_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        4 => {
            let s = |b: &mut Bytes<'_>| {
                b.pick(&[0, 1000, -1000, 500, -500, 30, 999, i16::MIN, i16::MAX], |b| b.u16() as i16)
            };
            let d = m::MANUAL_CONTROL_DATA {
                x: s(b),
                y: s(b),
                z: s(b),
                r: s(b),
                target: if b.u8().is_multiple_of(4) { b.u8() } else { 1 },
                ..m::MANUAL_CONTROL_DATA::DEFAULT
            };
            (m::MANUAL_CONTROL_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        5 | 6 => {
            let c: [u16; 8] = core::array::from_fn(|_| pulse(b));
            let (ts, tc) = target(b);
            let d = m::RC_CHANNELS_OVERRIDE_DATA {
                chan1_raw: c[0],
                chan2_raw: c[1],
                chan3_raw: c[2],
                chan4_raw: c[3],
                chan5_raw: c[4],
                chan6_raw: c[5],
                chan7_raw: c[6],
                chan8_raw: c[7],
                target_system: ts,
                target_component: tc,
                ..m::RC_CHANNELS_OVERRIDE_DATA::DEFAULT
            };
            (m::RC_CHANNELS_OVERRIDE_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        7 | 8 => {
            let k = b.u8() as usize;
            let mut name = [0u8; 16];
            let meta = PARAMS.get(k % (PARAMS.len() + 1));
            match meta {
                Some(meta) => name[..meta.name.len()].copy_from_slice(meta.name.as_bytes()),
                None => name.copy_from_slice(&core::array::from_fn::<u8, 16, _>(|_| b.u8())),
            }
            let value = match (b.u8() % 6, meta) {
                (0, Some(m)) => m.min,
                (1, Some(m)) => m.max,
                (2, Some(m)) => m.default,
                (3, Some(m)) => m.min + (m.max - m.min) * (b.u8() as f32 / 255.0),
                (4, Some(m)) => (m.min + (m.max - m.min) * (b.u8() as f32 / 255.0)).round(),
                _ => b.pick(&SPECIAL_F32, Bytes::f32),
            };
            let param_type = match b.u8() % 4 {
                0 => m::MavParamType::MAV_PARAM_TYPE_INT32,
                1 => m::MavParamType::MAV_PARAM_TYPE_UINT8,
                _ => m::MavParamType::MAV_PARAM_TYPE_REAL32,
            };
            let (ts, tc) = target(b);
            let d = m::PARAM_SET_DATA {
                param_value: value,
                target_system: ts,
                target_component: tc,
                param_id: name.into(),
                param_type,
            };
            (m::PARAM_SET_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        9 => {
            let (ts, tc) = target(b);
            let d = m::PARAM_REQUEST_LIST_DATA { target_system: ts, target_component: tc };
            (m::PARAM_REQUEST_LIST_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        10 => {
            let (ts, tc) = target(b);
            let d = m::PARAM_REQUEST_READ_DATA {
                param_index: b.pick(&[-1, 0, 46, 47, 48, i16::MAX, i16::MIN], |b| b.u16() as i16),
                target_system: ts,
                target_component: tc,
                param_id: core::array::from_fn::<u8, 16, _>(|_| b.u8()).into(),
            };
            (m::PARAM_REQUEST_READ_DATA::ID, ser(&|o| d.ser(version, o)))
        }
        _ => {
            // A listed message with a raw payload.
            let ids = super::inbound::READ_IDS;
            let id = ids[b.u8() as usize % ids.len()];
            let n = b.u8() as usize;
            (id, b.take(n).to_vec())
        }
    }
}

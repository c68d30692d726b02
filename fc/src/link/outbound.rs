//! The messages the vehicle sends, and their encoding.
//!
//! Queued messages are small descriptors: telemetry is filled in from the
//! vehicle's state when a frame is encoded, so one queued ATTITUDE becomes a
//! frame per client, each in that client's MAVLink version with its own
//! sequence numbers. Payloads are written at their wire offsets (tests check
//! them against the `mavlink` crate's decoders).

use super::framer::{MAX_FRAME_LEN, RxStats, encode_frame};
use crate::core::Telemetry;
use common::param::{PARAMS, ParamId, ParamSet, ParamValue};
use mavlink::MavlinkVersion;
use mavlink::MessageData;
use mavlink::dialects::common as m;

/// A message to send.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outbound {
    Heartbeat,
    SysStatus,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    ServoOutputRaw,
    ScaledImu,
    HilActuatorControls,
    ParamValue(ParamId),
    CommandAck {
        command: u16,
        result: u8,
        target_system: u8,
        target_component: u8,
    },
    StatusText {
        severity: u8,
        text: [u8; 50],
    },
    AutopilotVersion,
    ProtocolVersion,
    MissionCount {
        target_system: u8,
        target_component: u8,
        mission_type: u8,
    },
    Ftp(super::ftp::Reply),
    BatteryStatus,
    /// COMPONENT_METADATA: where the general metadata file is.
    ComponentMetadata,
    /// COMPONENT_INFORMATION, the same for ground stations before COMPONENT_METADATA.
    ComponentInformation,
    Ping {
        target_system: u8,
        target_component: u8,
        time_usec: u64,
        seq: u32,
    },
    Timesync {
        tc1: i64,
        ts1: i64,
    },
    /// PARAM_ERROR: a PARAM_SET refused (`index` -1 for a name unknown).
    ParamError {
        target_system: u8,
        target_component: u8,
        index: i16,
        name: [u8; 16],
        error: u8,
    },
    MessageInterval {
        message_id: u16,
        interval_us: i32,
    },
    /// NAMED_VALUE_INT: a diagnostic value by name (at most 10 characters).
    NamedValueInt {
        name: [u8; 10],
        value: i32,
    },
}

/// MAV_RESULT values.
pub mod result {
    pub const ACCEPTED: u8 = 0;
    pub const TEMPORARILY_REJECTED: u8 = 1;
    pub const DENIED: u8 = 2;
    pub const UNSUPPORTED: u8 = 3;
    pub const FAILED: u8 = 4;
}

/// MAV_SEVERITY values.
pub mod severity {
    pub const CRITICAL: u8 = 2;
    pub const WARNING: u8 = 4;
    pub const INFO: u8 = 6;
}

/// STATUSTEXT's text field, filled by `core::fmt` and cut at 50 bytes.
struct Text {
    buf: [u8; 50],
    len: usize,
}

impl core::fmt::Write for Text {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let n = s.len().min(self.buf.len() - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

impl Outbound {
    /// A STATUSTEXT, truncated to 50 bytes.
    pub fn status_text(severity: u8, text: &str) -> Self {
        let mut t = Text { buf: [0; 50], len: 0 };
        let _ = core::fmt::Write::write_str(&mut t, text);
        Outbound::StatusText { severity, text: t.buf }
    }

    /// A formatted STATUSTEXT, truncated to 50 bytes.
    pub fn status_fmt(severity: u8, args: core::fmt::Arguments<'_>) -> Self {
        let mut t = Text { buf: [0; 50], len: 0 };
        let _ = core::fmt::Write::write_fmt(&mut t, args);
        Outbound::StatusText { severity, text: t.buf }
    }
}

/// What the encoder reads to fill in telemetry.
#[derive(Clone, Copy, Debug)]
pub struct Context<'a> {
    pub telemetry: &'a Telemetry,
    pub params: &'a ParamSet,
    pub system_id: u8,
    pub component_id: u8,
    pub rx: RxStats,
    pub hil: bool,
    pub loop_stats: LoopStats,
    /// Frames refused by message signing since boot (SYS_STATUS errors_count3).
    pub signing_refused: u32,
}

/// How the board's control loop keeps time, over the last report window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// The control period.
    pub period_ns: u32,
    pub cycle_avg_ns: u32,
    pub cycle_max_ns: u32,
    /// Samples whose deadline passed before the previous one finished, since boot.
    pub overruns: u32,
}

impl LoopStats {
    /// Worst cycle as a share of the period, per mille (SYS_STATUS.load).
    pub fn load_per_mille(&self) -> u16 {
        if self.period_ns == 0 {
            return 0;
        }
        (self.cycle_max_ns as u64 * 1000 / self.period_ns as u64).min(u16::MAX as u64) as u16
    }
}

/// Per-destination encoder state: version, sequence number, and the link
/// id its frames carry when signed (MAVLink 2 signing keeps one timestamp
/// stream per sender and link id).
#[derive(Clone, Copy, Debug)]
pub struct Encoder {
    pub version: MavlinkVersion,
    sequence: u8,
    /// The peer has spoken MAVLink 2 on this link.
    peer_v2: bool,
    pub link_id: u8,
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new(MavlinkVersion::V2)
    }
}

struct Writer {
    b: [u8; 255],
}

impl Writer {
    fn u8(&mut self, at: usize, v: u8) {
        self.b[at] = v;
    }
    fn u16(&mut self, at: usize, v: u16) {
        self.b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, at: usize, v: u32) {
        self.b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, at: usize, v: u64) {
        self.b[at..at + 8].copy_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, at: usize, v: f32) {
        self.u32(at, v.to_bits());
    }
    fn f32s(&mut self, at: usize, v: &[f32]) {
        for (i, x) in v.iter().enumerate() {
            self.f32(at + 4 * i, *x);
        }
    }
    fn bytes(&mut self, at: usize, v: &[u8]) {
        self.b[at..at + v.len()].copy_from_slice(v);
    }
}

/// The charge left as MAVLink has it: percent, -1 (0xFF) unknown.
fn remaining_pct(b: &crate::commander::battery::BatteryState) -> u8 {
    b.remaining.map_or(0xFF, |r| (r * 100.0).clamp(0.0, 100.0) as u8)
}

/// One g as SCALED_IMU's milli-g count it (the standard gravity).
const G_M_S2: f32 = 9.80665;

/// AUTOPILOT_VERSION's flight_sw_version: the crate's version as
/// `major << 24 | minor << 16 | patch << 8`, FIRMWARE_VERSION_TYPE_OFFICIAL.
pub const VERSION: u32 = {
    let v = env!("CARGO_PKG_VERSION").as_bytes();
    let (mut parts, mut part, mut i) = ([0u32; 3], 0, 0);
    while i < v.len() && part < 3 {
        match v[i] {
            b'.' => part += 1,
            b'0'..=b'9' => parts[part] = parts[part] * 10 + (v[i] - b'0') as u32,
            _ => break,
        }
        i += 1;
    }
    parts[0] << 24 | parts[1] << 16 | parts[2] << 8 | 0xFF
};

/// MAV_PROTOCOL_CAPABILITY bits that are true of this vehicle.
pub const CAPABILITIES: u64 = {
    const PARAM_FLOAT: u64 = 0x2;
    const COMMAND_INT: u64 = 0x8;
    const FTP: u64 = 0x20;
    const SET_ATTITUDE_TARGET: u64 = 0x40;
    const MAVLINK2: u64 = 0x2000;
    const PARAM_ENCODE_C_CAST: u64 = 0x2_0000;
    PARAM_FLOAT | COMMAND_INT | FTP | SET_ATTITUDE_TARGET | MAVLINK2 | PARAM_ENCODE_C_CAST
};

const MODE_CUSTOM: u8 = 1;
const MODE_HIL: u8 = 32;
const MODE_STABILIZE: u8 = 16;
const MODE_MANUAL_INPUT: u8 = 64;
const MODE_ARMED: u8 = 128;

impl Encoder {
    pub fn new(version: MavlinkVersion) -> Self {
        Self { version, sequence: 0, peer_v2: false, link_id: 0 }
    }

    /// The same, its signed frames carrying `link_id`.
    pub fn with_link_id(mut self, link_id: u8) -> Self {
        self.link_id = link_id;
        self
    }

    /// The peer sent a frame in `version`: answer in it, except that once
    /// it has spoken MAVLink 2 the link stays MAVLink 2 (a stray or spoofed
    /// MAVLink 1 frame must not downgrade it).
    pub fn peer_spoke(&mut self, version: MavlinkVersion) {
        match version {
            MavlinkVersion::V2 => {
                self.peer_v2 = true;
                self.version = MavlinkVersion::V2;
            }
            MavlinkVersion::V1 if !self.peer_v2 => self.version = MavlinkVersion::V1,
            MavlinkVersion::V1 => {}
        }
    }

    /// Encode `msg` into `out`; `None` if it cannot go in this version.
    pub fn encode(&mut self, msg: &Outbound, ctx: &Context<'_>, out: &mut [u8; MAX_FRAME_LEN]) -> Option<usize> {
        let mut w = Writer { b: [0; 255] };
        let t = ctx.telemetry;
        let boot_ms = (t.time_us / 1000) as u32;
        // (message id, crc extra, MAVLink 1 length, MAVLink 2 length)
        let (id, extra, len_v1, len_v2) = match *msg {
            Outbound::Heartbeat => {
                w.u32(0, t.controller.max(0) as u32);
                w.u8(4, 2); // MAV_TYPE_QUADROTOR
                w.u8(5, 0); // MAV_AUTOPILOT_GENERIC
                let mut mode = MODE_CUSTOM | MODE_STABILIZE | MODE_MANUAL_INPUT;
                if t.armed {
                    mode |= MODE_ARMED;
                }
                if ctx.hil {
                    mode |= MODE_HIL;
                }
                w.u8(6, mode);
                // MAV_STATE: STANDBY, ACTIVE, CRITICAL (failsafe)
                w.u8(
                    7,
                    if t.failsafe.is_some() {
                        5
                    } else if t.armed {
                        4
                    } else {
                        3
                    },
                );
                w.u8(8, 3);
                (m::HEARTBEAT_DATA::ID, m::HEARTBEAT_DATA::EXTRA_CRC, 9, 9)
            }
            Outbound::SysStatus => {
                const GYRO: u32 = 1;
                const ACCEL: u32 = 2;
                const RATE: u32 = 0x400;
                const ATTITUDE: u32 = 0x800;
                const MOTORS: u32 = 0x8000;
                const AHRS: u32 = 0x20_0000;
                const PREARM: u32 = 0x1000_0000;
                const BATTERY: u32 = 0x200_0000;
                let mut present = GYRO | ACCEL | RATE | ATTITUDE | MOTORS | AHRS | PREARM;
                let mut health = RATE | ATTITUDE | MOTORS;
                if t.battery.voltage_v.is_some() {
                    present |= BATTERY;
                    if t.battery.level != crate::commander::battery::Level::Critical {
                        health |= BATTERY;
                    }
                }
                if t.imu_healthy {
                    health |= GYRO | ACCEL;
                }
                if t.aligned {
                    health |= AHRS | PREARM;
                }
                w.u32(0, present);
                w.u32(4, present);
                w.u32(8, health);
                w.u16(12, ctx.loop_stats.load_per_mille());
                let b = &t.battery;
                w.u16(14, b.voltage_v.map_or(u16::MAX, |v| (v * 1000.0).clamp(0.0, 65534.0) as u16));
                w.u16(16, b.voltage_v.map_or(-1, |_| (b.current_a * 100.0).clamp(0.0, 32767.0) as i16) as u16);
                w.u16(20, ctx.rx.crc_errors.min(u16::MAX as u32) as u16);
                w.u16(22, ctx.loop_stats.overruns.min(u16::MAX as u32) as u16);
                w.u16(24, t.imu_faults.min(u16::MAX as u32) as u16);
                w.u16(26, ctx.signing_refused.min(u16::MAX as u32) as u16);
                w.u8(30, remaining_pct(b));
                (m::SYS_STATUS_DATA::ID, m::SYS_STATUS_DATA::EXTRA_CRC, 31, 31)
            }
            Outbound::Attitude => {
                let e = t.estimate.euler;
                w.u32(0, boot_ms);
                w.f32s(4, &[e.roll_rad, e.pitch_rad, e.yaw_rad]);
                w.f32s(16, &t.estimate.rate_frd_rad_s);
                (m::ATTITUDE_DATA::ID, m::ATTITUDE_DATA::EXTRA_CRC, 28, 28)
            }
            Outbound::AttitudeQuaternion => {
                w.u32(0, boot_ms);
                w.f32s(4, &t.estimate.attitude.to_array());
                w.f32s(20, &t.estimate.rate_frd_rad_s);
                (m::ATTITUDE_QUATERNION_DATA::ID, m::ATTITUDE_QUATERNION_DATA::EXTRA_CRC, 32, 48)
            }
            Outbound::AttitudeTarget => {
                let e = t.setpoint.euler_rad;
                let q = common::frame::Quat::from_euler(common::frame::Euler {
                    roll_rad: e[0],
                    pitch_rad: e[1],
                    yaw_rad: e[2],
                });
                w.u32(0, boot_ms);
                w.f32s(4, &q.to_array());
                w.f32s(20, &t.setpoint.rate_frd_rad_s);
                w.f32(32, t.setpoint.thrust);
                (m::ATTITUDE_TARGET_DATA::ID, m::ATTITUDE_TARGET_DATA::EXTRA_CRC, 37, 37)
            }
            Outbound::ServoOutputRaw => {
                w.u32(0, t.time_us as u32);
                // servo1-4 the ESCs, servo5-8 the tilt servos (0 on the "+" quad).
                for (i, p) in t.outputs.esc_pulse_us.iter().chain(&t.outputs.servo_pulse_us).enumerate() {
                    w.u16(4 + 2 * i, *p);
                }
                (m::SERVO_OUTPUT_RAW_DATA::ID, m::SERVO_OUTPUT_RAW_DATA::EXTRA_CRC, 21, 21)
            }
            Outbound::ScaledImu => {
                // mG and mrad/s; FRD, so at rest z reads -1000 mG.
                let milli = |v: f32, unit: f32| (v / unit * 1000.0).clamp(i16::MIN as f32, i16::MAX as f32) as i16;
                w.u32(0, boot_ms);
                for (i, a) in t.accel_frd_m_s2.iter().enumerate() {
                    w.u16(4 + 2 * i, milli(*a, G_M_S2) as u16);
                }
                for (i, r) in t.estimate.rate_frd_rad_s.iter().enumerate() {
                    w.u16(10 + 2 * i, milli(*r, 1.0) as u16);
                }
                (m::SCALED_IMU_DATA::ID, m::SCALED_IMU_DATA::EXTRA_CRC, 22, 24)
            }
            Outbound::HilActuatorControls => {
                w.u64(0, t.time_us);
                for (i, p) in t.outputs.esc_pulse_us.iter().enumerate() {
                    w.f32(16 + 4 * i, (*p as f32 - 1000.0) * 1e-3);
                }
                w.u8(80, if t.armed { MODE_ARMED | MODE_HIL } else { MODE_HIL });
                (m::HIL_ACTUATOR_CONTROLS_DATA::ID, m::HIL_ACTUATOR_CONTROLS_DATA::EXTRA_CRC, 81, 81)
            }
            Outbound::ParamValue(pid) => {
                let meta = PARAMS.get(pid.0)?;
                let (value, ty) = match ctx.params.get(pid) {
                    ParamValue::Real(v) => (v, m::MavParamType::MAV_PARAM_TYPE_REAL32 as u8),
                    ParamValue::Int(i) => (i as f32, m::MavParamType::MAV_PARAM_TYPE_INT32 as u8), // C-cast encoding
                };
                w.f32(0, value);
                w.u16(4, PARAMS.len() as u16);
                w.u16(6, pid.0 as u16);
                w.bytes(8, meta.name.as_bytes());
                w.u8(24, ty);
                (m::PARAM_VALUE_DATA::ID, m::PARAM_VALUE_DATA::EXTRA_CRC, 25, 25)
            }
            Outbound::CommandAck { command, result, target_system, target_component } => {
                w.u16(0, command);
                w.u8(2, result);
                w.u8(8, target_system);
                w.u8(9, target_component);
                (m::COMMAND_ACK_DATA::ID, m::COMMAND_ACK_DATA::EXTRA_CRC, 3, 10)
            }
            Outbound::StatusText { severity, text } => {
                w.u8(0, severity);
                w.bytes(1, &text);
                (m::STATUSTEXT_DATA::ID, m::STATUSTEXT_DATA::EXTRA_CRC, 51, 51)
            }
            Outbound::AutopilotVersion => {
                w.u64(0, CAPABILITIES);
                w.u64(8, 0x5645_544F_5200_0000 | ctx.system_id as u64);
                w.u32(16, VERSION);
                w.u16(32, 0x1209); // pid.codes open-source vendor id
                w.u16(34, 0x0001);
                (m::AUTOPILOT_VERSION_DATA::ID, m::AUTOPILOT_VERSION_DATA::EXTRA_CRC, 60, 60)
            }
            Outbound::ProtocolVersion => {
                w.u16(0, 200);
                w.u16(2, 100);
                w.u16(4, 200);
                (m::PROTOCOL_VERSION_DATA::ID, m::PROTOCOL_VERSION_DATA::EXTRA_CRC, 22, 22)
            }
            Outbound::MissionCount { target_system, target_component, mission_type } => {
                w.u8(2, target_system);
                w.u8(3, target_component);
                w.u8(4, mission_type);
                (m::MISSION_COUNT_DATA::ID, m::MISSION_COUNT_DATA::EXTRA_CRC, 4, 9)
            }
            Outbound::Ftp(r) => {
                // target_network 0, then the payload from byte 3.
                w.u8(1, r.to.0);
                w.u8(2, r.to.1);
                w.u16(3, r.seq);
                w.u8(5, r.session);
                w.u8(6, r.opcode());
                let mut data = [0u8; super::ftp::DATA_MAX];
                let n = r.data(&mut data);
                w.u8(7, n as u8);
                w.u8(8, r.req_opcode);
                w.u8(9, r.burst_complete as u8);
                w.u32(11, r.offset);
                w.bytes(15, &data[..n]);
                (m::FILE_TRANSFER_PROTOCOL_DATA::ID, m::FILE_TRANSFER_PROTOCOL_DATA::EXTRA_CRC, 254, 254)
            }
            Outbound::BatteryStatus => {
                let b = &t.battery;
                w.u32(0, b.consumed_mah as i32 as u32);
                w.u32(4, -1i32 as u32); // energy consumed unknown
                w.u16(8, i16::MAX as u16); // temperature unknown
                // Cells not measured one by one: the pack in the first.
                for i in 0..10 {
                    w.u16(10 + 2 * i, u16::MAX);
                }
                w.u16(10, b.voltage_v.map_or(u16::MAX, |v| (v * 1000.0).clamp(0.0, 65534.0) as u16));
                w.u16(30, (b.current_a * 100.0).clamp(0.0, 32767.0) as i16 as u16);
                w.u8(33, 1); // MAV_BATTERY_FUNCTION_ALL
                w.u8(34, 1); // MAV_BATTERY_TYPE_LIPO
                w.u8(35, remaining_pct(b));
                let state = match b.level {
                    crate::commander::battery::Level::Normal => 1, // MAV_BATTERY_CHARGE_STATE_OK
                    crate::commander::battery::Level::Low => 2,    // LOW
                    crate::commander::battery::Level::Critical => 3, // CRITICAL
                };
                w.u8(40, state);
                (m::BATTERY_STATUS_DATA::ID, m::BATTERY_STATUS_DATA::EXTRA_CRC, 36, 54)
            }
            Outbound::ComponentMetadata => {
                w.u32(0, boot_ms);
                w.u32(4, super::ftp::FILE_CRCS[0]);
                w.bytes(8, common::metadata::GENERAL_URI.as_bytes());
                (m::COMPONENT_METADATA_DATA::ID, m::COMPONENT_METADATA_DATA::EXTRA_CRC, 108, 108)
            }
            Outbound::ComponentInformation => {
                w.u32(0, boot_ms);
                w.u32(4, super::ftp::FILE_CRCS[0]);
                w.bytes(12, common::metadata::GENERAL_URI.as_bytes());
                (m::COMPONENT_INFORMATION_DATA::ID, m::COMPONENT_INFORMATION_DATA::EXTRA_CRC, 212, 212)
            }
            Outbound::Ping { target_system, target_component, time_usec, seq } => {
                w.u64(0, time_usec);
                w.u32(8, seq);
                w.u8(12, target_system);
                w.u8(13, target_component);
                (m::PING_DATA::ID, m::PING_DATA::EXTRA_CRC, 14, 14)
            }
            Outbound::Timesync { tc1, ts1 } => {
                w.u64(0, tc1 as u64);
                w.u64(8, ts1 as u64);
                (m::TIMESYNC_DATA::ID, m::TIMESYNC_DATA::EXTRA_CRC, 16, 16)
            }
            Outbound::NamedValueInt { name, value } => {
                w.u32(0, boot_ms);
                w.u32(4, value as u32);
                w.bytes(8, &name);
                (m::NAMED_VALUE_INT_DATA::ID, m::NAMED_VALUE_INT_DATA::EXTRA_CRC, 18, 18)
            }
            Outbound::ParamError { target_system, target_component, index, name, error } => {
                w.u16(0, index as u16);
                w.u8(2, target_system);
                w.u8(3, target_component);
                w.bytes(4, &name);
                w.u8(20, error);
                // Id 345: MAVLink 2 only (encode_frame refuses it in 1).
                (m::PARAM_ERROR_DATA::ID, m::PARAM_ERROR_DATA::EXTRA_CRC, 21, 21)
            }
            Outbound::MessageInterval { message_id, interval_us } => {
                w.u32(0, interval_us as u32);
                w.u16(4, message_id);
                (m::MESSAGE_INTERVAL_DATA::ID, m::MESSAGE_INTERVAL_DATA::EXTRA_CRC, 6, 6)
            }
        };
        let len = if self.version == MavlinkVersion::V1 { len_v1 } else { len_v2 };
        let n =
            encode_frame(out, self.version, self.sequence, ctx.system_id, ctx.component_id, id, extra, &w.b[..len])?;
        self.sequence = self.sequence.wrapping_add(1);
        Some(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::framer::Decoder;
    use common::param;

    fn decode_all(bytes: &[u8]) -> Vec<(MavlinkVersion, m::MavMessage)> {
        let mut d = Decoder::default();
        let mut out = Vec::new();
        d.push(bytes, |f| {
            use mavlink::Message;
            out.push((f.version, m::MavMessage::parse(f.version, f.message_id, f.payload).expect("parses")))
        });
        out
    }

    fn context<'a>(t: &'a Telemetry, ps: &'a ParamSet, loop_stats: LoopStats) -> Context<'a> {
        Context {
            telemetry: t,
            params: ps,
            system_id: 1,
            component_id: 1,
            rx: RxStats::default(),
            hil: false,
            loop_stats,
            signing_refused: 0,
        }
    }

    fn telemetry() -> Telemetry {
        let mut t = Telemetry {
            time_us: 1_234_000,
            armed: true,
            controller: 2,
            accel_frd_m_s2: [0.0, 0.0, -G_M_S2],
            ..Telemetry::default()
        };
        t.estimate.euler = common::frame::Euler { roll_rad: 0.1, pitch_rad: -0.2, yaw_rad: 0.3 };
        t.estimate.rate_frd_rad_s = [0.01, 0.02, 0.03];
        t.outputs.esc_pulse_us = [1100, 1200, 1300, 1400];
        t.setpoint.thrust = 0.4;
        t.battery = crate::commander::battery::BatteryState {
            voltage_v: Some(15.2),
            current_a: 9.1,
            consumed_mah: 120.4,
            remaining: Some(0.62),
            level: crate::commander::battery::Level::Normal,
        };
        t
    }

    #[test]
    fn payloads_decode_with_the_mavlink_crate_in_both_versions() {
        let t = telemetry();
        let mut ps = ParamSet::default();
        ps.set(param::CTRL_TYPE, 2.0).unwrap();
        let loop_stats =
            LoopStats { period_ns: 10_000_000, cycle_avg_ns: 900_000, cycle_max_ns: 1_500_000, overruns: 3 };
        let ctx = context(&t, &ps, loop_stats);
        let msgs = [
            Outbound::Heartbeat,
            Outbound::SysStatus,
            Outbound::Attitude,
            Outbound::AttitudeQuaternion,
            Outbound::AttitudeTarget,
            Outbound::ServoOutputRaw,
            Outbound::ScaledImu,
            Outbound::BatteryStatus,
            Outbound::ParamValue(param::PP_OMEGA_N),
            Outbound::ParamValue(param::CTRL_TYPE),
            Outbound::CommandAck { command: 400, result: 0, target_system: 255, target_component: 190 },
            Outbound::status_text(severity::INFO, "hello"),
            Outbound::AutopilotVersion,
            Outbound::MissionCount { target_system: 255, target_component: 0, mission_type: 0 },
            Outbound::Ftp(crate::link::ftp::Reply {
                to: (255, 230),
                seq: 8,
                session: 3,
                req_opcode: 4,
                burst_complete: false,
                offset: 0,
                body: crate::link::ftp::Body::Nak(10),
            }),
            Outbound::Ping { target_system: 255, target_component: 0, time_usec: 99, seq: 5 },
            Outbound::Timesync { tc1: 5, ts1: 7 },
            Outbound::MessageInterval { message_id: 30, interval_us: 10_000 },
            Outbound::NamedValueInt { name: *b"LOOP_MAX\0\0", value: 1_500_000 },
        ];
        for version in [MavlinkVersion::V1, MavlinkVersion::V2] {
            let mut enc = Encoder::new(version);
            let mut bytes = Vec::new();
            for msg in &msgs {
                let mut out = [0u8; MAX_FRAME_LEN];
                let n = enc.encode(msg, &ctx, &mut out).unwrap();
                bytes.extend_from_slice(&out[..n]);
            }
            let got = decode_all(&bytes);
            assert_eq!(got.len(), msgs.len(), "{version:?}");
            for (v, msg) in &got {
                assert_eq!(*v, version);
                match msg {
                    m::MavMessage::HEARTBEAT(h) => {
                        assert_eq!(h.mavtype, m::MavType::MAV_TYPE_QUADROTOR);
                        assert!(h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
                        assert_eq!(h.system_status, m::MavState::MAV_STATE_ACTIVE);
                        assert_eq!(h.custom_mode, 2);
                    }
                    m::MavMessage::ATTITUDE(a) => {
                        assert_eq!((a.time_boot_ms, a.roll, a.pitch, a.yaw), (1234, 0.1, -0.2, 0.3));
                        assert_eq!(a.yawspeed, 0.03);
                    }
                    m::MavMessage::SERVO_OUTPUT_RAW(s) => assert_eq!((s.servo1_raw, s.servo4_raw), (1100, 1400)),
                    // Hovering: the specific force is one g up, -1000 mG on FRD's z.
                    m::MavMessage::SCALED_IMU(i) => assert_eq!((i.xacc, i.zacc, i.zgyro), (0, -1000, 30)),
                    m::MavMessage::ATTITUDE_TARGET(a) => assert_eq!(a.thrust, 0.4),
                    m::MavMessage::PARAM_VALUE(p) => {
                        let name = p.param_id.to_str().unwrap();
                        assert_eq!(p.param_count as usize, PARAMS.len());
                        if name == "CTRL_TYPE" {
                            assert_eq!((p.param_value, p.param_type), (2.0, m::MavParamType::MAV_PARAM_TYPE_INT32));
                        } else {
                            assert_eq!(name, "PP_OMEGA_N");
                            assert_eq!(p.param_value, 10.0);
                            assert_eq!(p.param_index as usize, param::PP_OMEGA_N.0);
                        }
                    }
                    m::MavMessage::COMMAND_ACK(a) => {
                        assert_eq!(a.command, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
                        assert_eq!(a.result, m::MavResult::MAV_RESULT_ACCEPTED);
                    }
                    m::MavMessage::STATUSTEXT(s) => assert_eq!(s.text.to_str().unwrap(), "hello"),
                    m::MavMessage::SYS_STATUS(s) => {
                        // 1.5 ms of a 10 ms period is 150 per mille; overruns in errors_count1.
                        assert_eq!((s.load, s.errors_count1), (150, 3));
                        assert_eq!((s.voltage_battery, s.current_battery, s.battery_remaining), (15_200, 910, 62));
                    }
                    m::MavMessage::BATTERY_STATUS(b) => {
                        assert_eq!((b.voltages[0], b.voltages[1], b.current_battery), (15_200, u16::MAX, 910));
                        assert_eq!((b.battery_remaining, b.current_consumed), (62, 120));
                        assert_eq!(b.mavtype, m::MavBatteryType::MAV_BATTERY_TYPE_LIPO);
                    }
                    m::MavMessage::NAMED_VALUE_INT(n) => {
                        assert_eq!((n.name.to_str().unwrap(), n.value, n.time_boot_ms), ("LOOP_MAX", 1_500_000, 1234));
                    }
                    m::MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                        assert_eq!((f.target_system, f.target_component), (255, 230));
                        assert_eq!(&f.payload[..9], &[8, 0, 3, 129, 1, 4, 0, 0, 0]);
                        assert_eq!(f.payload[12], 10);
                    }
                    m::MavMessage::AUTOPILOT_VERSION(a) => {
                        use m::MavProtocolCapability as C;
                        for c in [
                            C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
                            C::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                            C::MAV_PROTOCOL_CAPABILITY_FTP,
                        ] {
                            assert!(a.capabilities.contains(c), "{c:?}");
                        }
                        // The crate's version, 0.1.0 today.
                        let v = env!("CARGO_PKG_VERSION");
                        let sw = a.flight_sw_version;
                        assert_eq!(format!("{}.{}.{}", sw >> 24, (sw >> 16) & 0xff, (sw >> 8) & 0xff), v);
                    }
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn large_ids_are_skipped_on_mavlink1_only() {
        let t = telemetry();
        let ps = ParamSet::default();
        let ctx = context(&t, &ps, LoopStats::default());
        let mut out = [0u8; MAX_FRAME_LEN];
        assert!(Encoder::new(MavlinkVersion::V1).encode(&Outbound::ProtocolVersion, &ctx, &mut out).is_none());
        let n = Encoder::new(MavlinkVersion::V2).encode(&Outbound::ProtocolVersion, &ctx, &mut out).unwrap();
        match &decode_all(&out[..n])[0].1 {
            m::MavMessage::PROTOCOL_VERSION(p) => assert_eq!(p.version, 200),
            other => panic!("{other:?}"),
        }
        // Where the component metadata is: the general file over FTP, its CRC.
        for msg in [Outbound::ComponentMetadata, Outbound::ComponentInformation] {
            assert!(Encoder::new(MavlinkVersion::V1).encode(&msg, &ctx, &mut out).is_none());
            let n = Encoder::new(MavlinkVersion::V2).encode(&msg, &ctx, &mut out).unwrap();
            match &decode_all(&out[..n])[0].1 {
                m::MavMessage::COMPONENT_METADATA(c) => {
                    assert_eq!(c.uri.to_str().unwrap(), "mftp://general.json");
                    assert_eq!(c.file_crc, crate::link::ftp::FILE_CRCS[0]);
                }
                m::MavMessage::COMPONENT_INFORMATION(c) => {
                    assert_eq!(c.general_metadata_uri.to_str().unwrap(), "mftp://general.json");
                    assert_eq!(c.general_metadata_file_crc, crate::link::ftp::FILE_CRCS[0]);
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn a_refused_parameter_goes_out_as_param_error_with_the_dialects_codes() {
        // The codes common defines are MAV_PARAM_ERROR's.
        use common::param::Refusal;
        let dialect = [
            (Refusal::DoesNotExist, m::MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST),
            (Refusal::ValueOutOfRange, m::MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
            (Refusal::PermissionDenied, m::MavParamError::MAV_PARAM_ERROR_PERMISSION_DENIED),
            (Refusal::TypeMismatch, m::MavParamError::MAV_PARAM_ERROR_TYPE_MISMATCH),
        ];
        let t = telemetry();
        let ps = ParamSet::default();
        let ctx = context(&t, &ps, LoopStats::default());
        for (r, want) in dialect {
            assert_eq!(r.code() as u32, want as u32, "{r:?}");
            let mut name = [0u8; 16];
            name[..8].copy_from_slice(b"PP_ZETA\0");
            let msg =
                Outbound::ParamError { target_system: 255, target_component: 190, index: 9, name, error: r.code() };
            let mut out = [0u8; MAX_FRAME_LEN];
            assert!(Encoder::new(MavlinkVersion::V1).encode(&msg, &ctx, &mut out).is_none(), "id 345: MAVLink 2 only");
            let n = Encoder::new(MavlinkVersion::V2).encode(&msg, &ctx, &mut out).unwrap();
            match &decode_all(&out[..n])[0].1 {
                m::MavMessage::PARAM_ERROR(e) => {
                    assert_eq!((e.target_system, e.target_component, e.param_index), (255, 190, 9));
                    assert_eq!(e.param_id.to_str().unwrap(), "PP_ZETA");
                    assert_eq!(e.error, want);
                }
                other => panic!("{other:?}"),
            }
        }
    }
}

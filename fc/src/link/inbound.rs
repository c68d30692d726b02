//! The messages the vehicle accepts, decoded from checked frames.
//!
//! Payloads are read field by field at their wire offsets after zero
//! padding (MAVLink 2 trims trailing zeros), so an enum value outside the
//! dialect never loses a whole message: an unknown command is still seen
//! and answered UNSUPPORTED.

use super::framer::Frame;
use mavlink::MessageData;
use mavlink::dialects::common as m;

/// A decoded inbound message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Inbound {
    Heartbeat {
        mav_type: u8,
        autopilot: u8,
    },
    SetAttitudeTarget {
        target: Target,
        q: [f32; 4],
        body_rate_rad_s: [f32; 3],
        thrust: f32,
        type_mask: u8,
    },
    ManualControl {
        target_system: u8,
        x: i16,
        y: i16,
        z: i16,
        r: i16,
    },
    RcChannelsOverride {
        target: Target,
        channels_us: [u16; 8],
    },
    ParamRequestList {
        target: Target,
    },
    ParamRequestRead {
        target: Target,
        index: i16,
        name: [u8; 16],
    },
    ParamSet {
        target: Target,
        name: [u8; 16],
        value: f32,
        param_type: u8,
    },
    Command {
        target: Target,
        command: u16,
        params: [f32; 7],
        int: bool,
    },
    MissionRequestList {
        target: Target,
        mission_type: u8,
    },
    FileTransfer {
        target: Target,
        request: super::ftp::Request,
    },
    Ping {
        target: Target,
        time_usec: u64,
        seq: u32,
    },
    Timesync {
        tc1: i64,
        ts1: i64,
    },
    HilSensor {
        time_usec: u64,
        accel_frd_m_s2: [f32; 3],
        gyro_frd_rad_s: [f32; 3],
    },
    /// SETUP_SIGNING: a new signing key (all zero with timestamp 0: signing off).
    SetupSigning {
        target: Target,
        key: [u8; 32],
        initial_timestamp: u64,
    },
    /// A valid frame of a message the vehicle does not act on.
    Ignored(u32),
}

/// The addressee of a message; 0 means everyone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Target {
    pub system: u8,
    pub component: u8,
}

impl Target {
    pub fn includes(&self, system: u8, component: u8) -> bool {
        (self.system == 0 || self.system == system) && (self.component == 0 || self.component == component)
    }
}

struct Reader {
    b: [u8; 255],
}

impl Reader {
    fn new(payload: &[u8]) -> Self {
        let mut b = [0u8; 255];
        b[..payload.len()].copy_from_slice(payload);
        Self { b }
    }
    fn u8(&self, at: usize) -> u8 {
        self.b[at]
    }
    fn u16(&self, at: usize) -> u16 {
        u16::from_le_bytes([self.b[at], self.b[at + 1]])
    }
    fn i16(&self, at: usize) -> i16 {
        self.u16(at) as i16
    }
    fn u32(&self, at: usize) -> u32 {
        u32::from_le_bytes([self.b[at], self.b[at + 1], self.b[at + 2], self.b[at + 3]])
    }
    fn f32(&self, at: usize) -> f32 {
        f32::from_bits(self.u32(at))
    }
    fn u64(&self, at: usize) -> u64 {
        self.u32(at) as u64 | (self.u32(at + 4) as u64) << 32
    }
    fn f32s<const N: usize>(&self, at: usize) -> [f32; N] {
        core::array::from_fn(|i| self.f32(at + 4 * i))
    }
    fn target(&self, at: usize) -> Target {
        Target { system: self.b[at], component: self.b[at + 1] }
    }
    fn name(&self, at: usize) -> [u8; 16] {
        core::array::from_fn(|i| self.b[at + i])
    }
}

/// Decode a checked frame.
pub fn decode(frame: &Frame<'_>) -> Inbound {
    let r = Reader::new(frame.payload);
    match frame.message_id {
        m::HEARTBEAT_DATA::ID => Inbound::Heartbeat { mav_type: r.u8(4), autopilot: r.u8(5) },
        m::SET_ATTITUDE_TARGET_DATA::ID => Inbound::SetAttitudeTarget {
            target: r.target(36),
            q: r.f32s(4),
            body_rate_rad_s: r.f32s(20),
            thrust: r.f32(32),
            type_mask: r.u8(38),
        },
        m::MANUAL_CONTROL_DATA::ID => {
            Inbound::ManualControl { target_system: r.u8(10), x: r.i16(0), y: r.i16(2), z: r.i16(4), r: r.i16(6) }
        }
        m::RC_CHANNELS_OVERRIDE_DATA::ID => {
            Inbound::RcChannelsOverride { target: r.target(16), channels_us: core::array::from_fn(|i| r.u16(2 * i)) }
        }
        m::PARAM_REQUEST_LIST_DATA::ID => Inbound::ParamRequestList { target: r.target(0) },
        m::PARAM_REQUEST_READ_DATA::ID => {
            Inbound::ParamRequestRead { target: r.target(2), index: r.i16(0), name: r.name(4) }
        }
        m::PARAM_SET_DATA::ID => {
            Inbound::ParamSet { target: r.target(4), name: r.name(6), value: r.f32(0), param_type: r.u8(22) }
        }
        m::COMMAND_LONG_DATA::ID => {
            Inbound::Command { target: r.target(30), command: r.u16(28), params: r.f32s(0), int: false }
        }
        m::COMMAND_INT_DATA::ID => {
            let p4: [f32; 4] = r.f32s(0);
            // x and y are scaled integers (degE7 or metres * 1e4): kept as numbers.
            let params = [p4[0], p4[1], p4[2], p4[3], r.u32(16) as i32 as f32, r.u32(20) as i32 as f32, r.f32(24)];
            Inbound::Command { target: r.target(30), command: r.u16(28), params, int: true }
        }
        m::MISSION_REQUEST_LIST_DATA::ID => Inbound::MissionRequestList { target: r.target(0), mission_type: r.u8(2) },
        m::FILE_TRANSFER_PROTOCOL_DATA::ID => {
            // The payload from byte 3: seq, session, opcode, size, req_opcode,
            // burst_complete, padding, offset, data.
            let request = super::ftp::Request {
                seq: r.u16(3),
                session: r.u8(5),
                opcode: r.u8(6),
                size: r.u8(7),
                offset: r.u32(11),
                path: core::array::from_fn(|i| r.u8(15 + i)),
            };
            Inbound::FileTransfer { target: r.target(1), request }
        }
        m::PING_DATA::ID => Inbound::Ping { target: r.target(12), time_usec: r.u64(0), seq: r.u32(8) },
        m::TIMESYNC_DATA::ID => Inbound::Timesync { tc1: r.u64(0) as i64, ts1: r.u64(8) as i64 },
        m::HIL_SENSOR_DATA::ID => {
            Inbound::HilSensor { time_usec: r.u64(0), accel_frd_m_s2: r.f32s(8), gyro_frd_rad_s: r.f32s(20) }
        }
        m::SETUP_SIGNING_DATA::ID => Inbound::SetupSigning {
            target: r.target(8),
            key: core::array::from_fn(|i| r.b[10 + i]),
            initial_timestamp: r.u64(0),
        },
        id => Inbound::Ignored(id),
    }
}

//! `link::inbound::decode` on frames of any message id and payload.
//!
//! Input: a flags byte (bit 0: MAVLink 2; bit 1: id from the list of
//! messages the vehicle reads, else a raw 24-bit id), the id byte(s), then
//! the payload (at most 255 bytes, as the framer guarantees). Checked: no
//! panic; `Ignored` exactly for the ids not read; every field equals what the
//! mavlink crate's own parser reads from the same payload (when that parser
//! accepts it: it refuses enum values outside the dialect); trailing zeros
//! (MAVLink 2 trimming) change nothing.

use super::Bytes;
use fc::link::MavlinkVersion;
use fc::link::framer::{Frame, MAX_FRAME_LEN, crc_extra, encode_frame};
use fc::link::inbound::{Inbound, Target, decode};
use mavlink::MessageData;
use mavlink::dialects::common as m;

/// The messages `decode` reads; every other id is `Ignored`.
pub const READ_IDS: [u32; 15] = [
    m::HEARTBEAT_DATA::ID,
    m::SET_ATTITUDE_TARGET_DATA::ID,
    m::MANUAL_CONTROL_DATA::ID,
    m::RC_CHANNELS_OVERRIDE_DATA::ID,
    m::PARAM_REQUEST_LIST_DATA::ID,
    m::PARAM_REQUEST_READ_DATA::ID,
    m::PARAM_SET_DATA::ID,
    m::COMMAND_LONG_DATA::ID,
    m::COMMAND_INT_DATA::ID,
    m::MISSION_REQUEST_LIST_DATA::ID,
    m::FILE_TRANSFER_PROTOCOL_DATA::ID,
    m::PING_DATA::ID,
    m::TIMESYNC_DATA::ID,
    m::HIL_SENSOR_DATA::ID,
    m::SETUP_SIGNING_DATA::ID,
];

pub fn check(data: &[u8]) {
    let mut b = Bytes::new(data);
    let flags = b.u8();
    let version = if flags & 1 != 0 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
    let id = if flags & 2 != 0 {
        READ_IDS[b.u8() as usize % READ_IDS.len()]
    } else {
        u32::from_le_bytes([b.u8(), b.u8(), b.u8(), 0])
    };
    let payload = b.take(255);
    let mut raw = [0u8; MAX_FRAME_LEN];
    let raw_len = encode_frame(&mut raw, version, 0, 255, 190, id, crc_extra(id).unwrap_or(0), payload).unwrap_or(0);
    let frame = Frame {
        version,
        sequence: 0,
        system_id: 255,
        component_id: 190,
        message_id: id,
        payload,
        raw: &raw[..raw_len],
    };
    let got = decode(&frame);
    if let Inbound::Ignored(ignored) = got {
        assert_eq!(ignored, id, "Ignored carries another id");
        assert!(!READ_IDS.contains(&id), "message {id} is read but decoded as {got:?}");
        return;
    }
    // Zero padding is what MAVLink 2 trims: it must not matter.
    let mut padded = [0u8; 255];
    padded[..payload.len()].copy_from_slice(payload);
    let longer = decode(&Frame { payload: &padded, ..frame });
    assert_eq!(format!("{got:?}"), format!("{longer:?}"), "trailing zeros changed the message");
    // A message this harness does not know yet: nothing to compare it with.
    if READ_IDS.contains(&id) {
        against_mavlink(version, id, payload, &got);
    }
}

fn bits<const N: usize>(a: [f32; N]) -> [u32; N] {
    a.map(f32::to_bits)
}

fn target(system: u8, component: u8) -> Target {
    Target { system, component }
}

/// The same fields as the mavlink crate reads them.
fn against_mavlink(version: MavlinkVersion, id: u32, payload: &[u8], got: &Inbound) {
    fn parse<T: MessageData>(version: MavlinkVersion, payload: &[u8]) -> Option<T> {
        T::deser(version, payload).ok()
    }
    match (id, *got) {
        (m::HEARTBEAT_DATA::ID, Inbound::Heartbeat { mav_type, autopilot }) => {
            if let Some(d) = parse::<m::HEARTBEAT_DATA>(version, payload) {
                assert_eq!((mav_type, autopilot), (d.mavtype as u32 as u8, d.autopilot as u32 as u8));
            }
        }
        (
            m::SET_ATTITUDE_TARGET_DATA::ID,
            Inbound::SetAttitudeTarget { target: t, q, body_rate_rad_s, thrust, type_mask },
        ) => {
            if let Some(d) = parse::<m::SET_ATTITUDE_TARGET_DATA>(version, payload) {
                assert_eq!(t, target(d.target_system, d.target_component));
                assert_eq!(bits(q), bits(d.q));
                assert_eq!(bits(body_rate_rad_s), bits([d.body_roll_rate, d.body_pitch_rate, d.body_yaw_rate]));
                assert_eq!(thrust.to_bits(), d.thrust.to_bits());
                assert_eq!(type_mask, d.type_mask.bits());
            }
        }
        (m::MANUAL_CONTROL_DATA::ID, Inbound::ManualControl { target_system, x, y, z, r }) => {
            if let Some(d) = parse::<m::MANUAL_CONTROL_DATA>(version, payload) {
                assert_eq!((target_system, x, y, z, r), (d.target, d.x, d.y, d.z, d.r));
            }
        }
        (m::RC_CHANNELS_OVERRIDE_DATA::ID, Inbound::RcChannelsOverride { target: t, channels_us }) => {
            if let Some(d) = parse::<m::RC_CHANNELS_OVERRIDE_DATA>(version, payload) {
                assert_eq!(t, target(d.target_system, d.target_component));
                let want = [
                    d.chan1_raw,
                    d.chan2_raw,
                    d.chan3_raw,
                    d.chan4_raw,
                    d.chan5_raw,
                    d.chan6_raw,
                    d.chan7_raw,
                    d.chan8_raw,
                ];
                assert_eq!(channels_us, want);
            }
        }
        (m::PARAM_REQUEST_LIST_DATA::ID, Inbound::ParamRequestList { target: t }) => {
            if let Some(d) = parse::<m::PARAM_REQUEST_LIST_DATA>(version, payload) {
                assert_eq!(t, target(d.target_system, d.target_component));
            }
        }
        (m::PARAM_REQUEST_READ_DATA::ID, Inbound::ParamRequestRead { target: t, index, name }) => {
            if let Some(d) = parse::<m::PARAM_REQUEST_READ_DATA>(version, payload) {
                assert_eq!((t, index, name), (target(d.target_system, d.target_component), d.param_index, *d.param_id));
            }
        }
        (m::PARAM_SET_DATA::ID, Inbound::ParamSet { target: t, name, value, param_type }) => {
            if let Some(d) = parse::<m::PARAM_SET_DATA>(version, payload) {
                assert_eq!((t, name), (target(d.target_system, d.target_component), *d.param_id));
                assert_eq!((value.to_bits(), param_type), (d.param_value.to_bits(), d.param_type as u32 as u8));
            }
        }
        (m::COMMAND_LONG_DATA::ID, Inbound::Command { target: t, command, params, int }) => {
            assert!(!int);
            if let Some(d) = parse::<m::COMMAND_LONG_DATA>(version, payload) {
                assert_eq!((t, command), (target(d.target_system, d.target_component), d.command as u32 as u16));
                let want = [d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7];
                assert_eq!(bits(params), bits(want));
            }
        }
        (m::COMMAND_INT_DATA::ID, Inbound::Command { target: t, command, params, int }) => {
            assert!(int);
            if let Some(d) = parse::<m::COMMAND_INT_DATA>(version, payload) {
                assert_eq!((t, command), (target(d.target_system, d.target_component), d.command as u32 as u16));
                let want = [d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z];
                assert_eq!(bits(params), bits(want));
            }
        }
        (m::MISSION_REQUEST_LIST_DATA::ID, Inbound::MissionRequestList { target: t, mission_type }) => {
            if let Some(d) = parse::<m::MISSION_REQUEST_LIST_DATA>(version, payload) {
                assert_eq!(
                    (t, mission_type),
                    (target(d.target_system, d.target_component), d.mission_type as u32 as u8)
                );
            }
        }
        (m::FILE_TRANSFER_PROTOCOL_DATA::ID, Inbound::FileTransfer { target: t, request: r }) => {
            if let Some(d) = parse::<m::FILE_TRANSFER_PROTOCOL_DATA>(version, payload) {
                // The FTP header inside the payload: seq u16, session, opcode,
                // size, req_opcode, burst_complete, padding, offset u32, data.
                let p = &d.payload;
                assert_eq!(t, target(d.target_system, d.target_component));
                assert_eq!((r.seq, r.session, r.opcode, r.size), (u16::from_le_bytes([p[0], p[1]]), p[2], p[3], p[4]));
                assert_eq!(r.offset, u32::from_le_bytes([p[8], p[9], p[10], p[11]]));
                assert_eq!(&r.path[..], &p[12..12 + r.path.len()]);
            }
        }
        (m::PING_DATA::ID, Inbound::Ping { target: t, time_usec, seq }) => {
            if let Some(d) = parse::<m::PING_DATA>(version, payload) {
                assert_eq!((t, time_usec, seq), (target(d.target_system, d.target_component), d.time_usec, d.seq));
            }
        }
        (m::TIMESYNC_DATA::ID, Inbound::Timesync { tc1, ts1 }) => {
            if let Some(d) = parse::<m::TIMESYNC_DATA>(version, payload) {
                assert_eq!((tc1, ts1), (d.tc1, d.ts1));
            }
        }
        (m::HIL_SENSOR_DATA::ID, Inbound::HilSensor { time_usec, accel_frd_m_s2, gyro_frd_rad_s }) => {
            if let Some(d) = parse::<m::HIL_SENSOR_DATA>(version, payload) {
                assert_eq!(time_usec, d.time_usec);
                assert_eq!(bits(accel_frd_m_s2), bits([d.xacc, d.yacc, d.zacc]));
                assert_eq!(bits(gyro_frd_rad_s), bits([d.xgyro, d.ygyro, d.zgyro]));
            }
        }
        (m::SETUP_SIGNING_DATA::ID, Inbound::SetupSigning { target: t, key, initial_timestamp }) => {
            if let Some(d) = parse::<m::SETUP_SIGNING_DATA>(version, payload) {
                assert_eq!(t, target(d.target_system, d.target_component));
                assert_eq!((key, initial_timestamp), (d.secret_key, d.initial_timestamp));
            }
        }
        (id, got) => panic!("message {id} decoded as {got:?}"),
    }
}

//! The endpoint fed at every chunk size, and a foreign writer's capture.

use common::airframe::Airframe;
use common::param::ParamSet;
use fc::link::framer::Decoder;
use fc::link::outbound::Outbound;
use fc::vehicle::{Vehicle, VehicleConfig};
use mavlink::dialects::common as m;
use mavlink::{MavHeader, MavlinkVersion};

fn client_stream() -> Vec<u8> {
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    let mut s = vec![0x55, 0xFD, 0x02, 0xFE];
    let msgs = [
        m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
            param_index: 3,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            command: m::MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: 148.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        m::MavMessage::MISSION_REQUEST_LIST(m::MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 0,
            target_component: 0,
            param_id: "PP_ZETA".into(),
        }),
    ];
    for (i, msg) in msgs.iter().enumerate() {
        let version = if i % 2 == 0 { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
        let mut f = Vec::new();
        mavlink::write_versioned_msg(&mut f, version, h, msg).unwrap();
        if i == 2 {
            // A copy with a broken checksum first, then the good one.
            let mut bad = f.clone();
            let n = bad.len();
            bad[n - 1] ^= 0x5A;
            s.extend_from_slice(&bad);
        }
        s.extend_from_slice(&f);
        s.extend_from_slice(&[0xFE, 0x09]); // a truncated start of a frame
    }
    s
}

fn replies(chunk: usize) -> (Vec<Outbound>, u32) {
    let mut v = Vehicle::new(&Airframe::quad_plus(), ParamSet::default(), VehicleConfig::default()).unwrap();
    for c in client_stream().chunks(chunk) {
        v.receive(0, c);
    }
    let mut out = Vec::new();
    while let Some(m) = v.pop() {
        out.push(m);
    }
    (out, v.rx_stats().crc_errors)
}

#[test]
fn every_chunk_size_gives_the_same_replies() {
    let (want, crc_errors) = replies(usize::MAX);
    assert_eq!(want.len(), 5, "{want:?}"); // param, ack + version, mission count, param
    assert!(crc_errors >= 1);
    assert!(matches!(want[0], Outbound::ParamValue(common::param::ParamId(3))));
    assert!(matches!(want[4], Outbound::ParamValue(id) if id == common::param::PP_ZETA));
    for chunk in 1..client_stream().len() {
        assert_eq!(replies(chunk).0, want, "chunk size {chunk}");
    }
}

#[test]
fn a_mavproxy_telemetry_log_decodes_without_checksum_errors() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mavproxy-session.tlog");
    let data = std::fs::read(path).expect("the MAVProxy fixture in fc/tests/fixtures");
    // Records: 8-byte big-endian time, then one frame.
    let (mut at, mut records, mut last_us) = (0, 0, 0u64);
    let mut d = Decoder::default();
    let mut frames = 0;
    while at + 8 < data.len() {
        let t = u64::from_be_bytes(data[at..at + 8].try_into().unwrap());
        assert!(t >= last_us, "time goes forward");
        last_us = t;
        let f = &data[at + 8..];
        let len = match f[0] {
            0xFD => 10 + f[1] as usize + 2 + if f[2] & 1 != 0 { 13 } else { 0 },
            0xFE => 6 + f[1] as usize + 2,
            other => panic!("record {records} starts with {other:#x}"),
        };
        d.push(&f[..len], |_| frames += 1);
        at += 8 + len;
        records += 1;
    }
    assert_eq!(at, data.len(), "the log ends on a record boundary");
    assert_eq!(frames, records);
    assert_eq!(d.stats().crc_errors, 0);
    assert!(records > 100);
    // Fed raw, the timestamps are garbage between frames: still every frame.
    let mut raw = Decoder::default();
    let mut raw_frames = 0;
    raw.push(&data, |_| raw_frames += 1);
    assert!(raw_frames as f64 >= 0.95 * records as f64, "{raw_frames} of {records}");
}

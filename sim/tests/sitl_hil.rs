//! `fc-sitl run --hil` over real UDP on loopback: sensors in as HIL_SENSOR,
//! motor commands out as HIL_ACTUATOR_CONTROLS, one step per sensor sample.

use mavlink::dialects::common as m;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Vehicle(Child);

impl Drop for Vehicle {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn send(sock: &UdpSocket, msg: &m::MavMessage) {
    let mut buf = Vec::new();
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, h, msg).unwrap();
    // Refused until the vehicle has bound its port: the loop retries.
    let _ = sock.send(&buf);
}

fn recv_all(sock: &UdpSocket, out: &mut Vec<m::MavMessage>) {
    let mut buf = [0u8; 2048];
    let mut dec = fc::link::framer::Decoder::default();
    while let Ok(n) = sock.recv(&mut buf) {
        dec.push(&buf[..n], |f| {
            if let Ok(msg) = m::MavMessage::parse(f.version, f.message_id, f.payload) {
                out.push(msg);
            }
        });
    }
}

fn hil_sensor(t_us: u64) -> m::MavMessage {
    m::MavMessage::HIL_SENSOR(m::HIL_SENSOR_DATA {
        time_usec: t_us,
        zacc: -9.81,
        fields_updated: m::HilSensorUpdatedFlags::from_bits_truncate(0x3F),
        ..Default::default()
    })
}

#[test]
fn hil_mode_steps_on_each_sensor_sample_and_answers_with_actuator_controls() {
    let port = free_udp_port();
    let dir = std::env::temp_dir().join(format!("vetor-hil-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _vehicle = Vehicle(
        Command::new(env!("CARGO_BIN_EXE_fc-sitl"))
            .args(["run", "--hil", "--listen", &format!("127.0.0.1:{port}")])
            .arg("--param-file")
            .arg(dir.join("params.bin"))
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.connect(("127.0.0.1", port)).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let heartbeat = m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
        mavtype: m::MavType::MAV_TYPE_GCS,
        autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: m::MavModeFlag::empty(),
        ..Default::default()
    });
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut t_us = 0u64;
    let mut step = |got: &mut Vec<m::MavMessage>, extra: Option<&m::MavMessage>| {
        t_us += 10_000;
        send(&sock, &heartbeat);
        if let Some(x) = extra {
            send(&sock, x);
        }
        send(&sock, &hil_sensor(t_us));
        recv_all(&sock, got);
        t_us
    };
    // Until the vehicle answers (it may still be starting), then align for 1.5 s.
    while !got.iter().any(|x| matches!(x, m::MavMessage::HIL_ACTUATOR_CONTROLS(_))) {
        assert!(Instant::now() < deadline, "no HIL_ACTUATOR_CONTROLS");
        step(&mut got, None);
    }
    let mut now_us = 0;
    for _ in 0..150 {
        now_us = step(&mut got, None);
    }
    let controls: Vec<&m::HIL_ACTUATOR_CONTROLS_DATA> = got
        .iter()
        .filter_map(|x| if let m::MavMessage::HIL_ACTUATOR_CONTROLS(c) = x { Some(c) } else { None })
        .collect();
    assert!(controls.len() >= 100, "one answer per sensor sample: {}", controls.len());
    assert!(controls.iter().all(|c| c.controls[..4].iter().all(|&u| u == 0.0)), "disarmed: motors stopped");
    // Vehicle time is the sensor time.
    let last_att =
        got.iter().rev().find_map(|x| if let m::MavMessage::ATTITUDE(a) = x { Some(a.time_boot_ms) } else { None });
    assert!((last_att.unwrap() as i64 - (now_us / 1000) as i64).abs() <= 20);
    let arm = m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        command: m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    got.clear();
    step(&mut got, Some(&arm));
    let hover = m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
        q: [1.0, 0.0, 0.0, 0.0],
        thrust: common::param::PARAMS[common::param::THR_HOVER.0].default,
        target_system: 1,
        target_component: 1,
        type_mask: m::AttitudeTargetTypemask::from_bits_truncate(7),
        ..Default::default()
    });
    for _ in 0..20 {
        step(&mut got, Some(&hover));
    }
    let acked = got.iter().any(|x| {
        matches!(x, m::MavMessage::COMMAND_ACK(a) if a.command == m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
            && a.result == m::MavResult::MAV_RESULT_ACCEPTED)
    });
    assert!(acked, "arm accepted");
    let last = got
        .iter()
        .rev()
        .find_map(|x| if let m::MavMessage::HIL_ACTUATOR_CONTROLS(c) = x { Some(c.clone()) } else { None })
        .unwrap();
    // Hover thrust maps to about 1440 us: 0.44 of the ESC range on every motor.
    for u in &last.controls[..4] {
        assert!((u - 0.44).abs() < 0.03, "{:?}", &last.controls[..4]);
    }
    assert!(last.mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    std::fs::remove_dir_all(&dir).ok();
}

//! `fc-sitl run`'s UDP side against hostile and interleaved clients on
//! loopback: a client is learned only from a valid frame, each client's
//! frames are decoded apart from the others', and learned clients are capped;
//! and the loop it shares with the firmware: parameters are stored only
//! while disarmed, and the loop's timing is reported.

use mavlink::dialects::common as m;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Vehicle(Child, u16, std::path::PathBuf);

impl Drop for Vehicle {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start() -> Vehicle {
    let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let dir = std::env::temp_dir().join(format!("vetor-sitl-udp-{}-{port}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_fc-sitl"))
        .args(["run", "--listen", &format!("127.0.0.1:{port}"), "--speed", "1"])
        .arg("--param-file")
        .arg(dir.join("params.bin"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("fc-sitl runs");
    Vehicle(child, port, dir.join("params.bin"))
}

fn client(v: &Vehicle) -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.connect(("127.0.0.1", v.1)).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    s
}

fn frame(msg: &m::MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, h, msg).unwrap();
    buf
}

fn heartbeat() -> Vec<u8> {
    frame(&m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
        mavtype: m::MavType::MAV_TYPE_GCS,
        autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
        mavlink_version: 3,
        ..Default::default()
    }))
}

fn param_read(name: &str) -> Vec<u8> {
    frame(&m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
    }))
}

/// What arrives on `s` for `wait`: datagrams, and the messages in them.
fn listen(s: &UdpSocket, wait: Duration) -> (usize, Vec<m::MavMessage>) {
    let mut buf = [0u8; 4096];
    let mut dec = fc::link::framer::Decoder::default();
    let (mut datagrams, mut msgs) = (0, Vec::new());
    let end = Instant::now() + wait;
    while Instant::now() < end {
        if let Ok(n) = s.recv(&mut buf) {
            datagrams += 1;
            dec.push(&buf[..n], |f| {
                if let Ok(msg) = m::MavMessage::parse(f.version, f.message_id, f.payload) {
                    msgs.push(msg);
                }
            });
        }
    }
    (datagrams, msgs)
}

/// Send `data` until the vehicle answers (it may still be binding its port).
fn learn(v: &Vehicle) -> UdpSocket {
    let s = client(v);
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end {
        let _ = s.send(&heartbeat());
        if listen(&s, Duration::from_millis(200)).0 > 0 {
            return s;
        }
    }
    panic!("fc-sitl never answered");
}

fn param_values(msgs: &[m::MavMessage], name: &str) -> usize {
    msgs.iter().filter(|x| matches!(x, m::MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok(name))).count()
}

#[test]
fn a_datagram_without_a_valid_frame_teaches_the_vehicle_nothing() {
    let v = start();
    let _known = learn(&v);
    let junk = client(&v);
    for _ in 0..20 {
        junk.send(&[0x00]).unwrap();
        junk.send(&[0xFE; 300]).unwrap();
    }
    let (datagrams, _) = listen(&junk, Duration::from_millis(1500));
    assert_eq!(datagrams, 0, "junk from an unknown address must not start a stream to it");
}

#[test]
fn a_frame_split_around_another_clients_datagram_still_decodes() {
    let v = start();
    let a = learn(&v);
    let b = learn(&v);
    listen(&a, Duration::from_millis(100));
    for _ in 0..5 {
        let req = param_read("PP_OMEGA_N");
        let (first, second) = req.split_at(req.len() / 2);
        a.send(first).unwrap();
        b.send(&heartbeat()).unwrap();
        a.send(second).unwrap();
    }
    let (_, msgs) = listen(&a, Duration::from_millis(1500));
    assert_eq!(param_values(&msgs, "PP_OMEGA_N"), 5, "every split request was answered");
}

#[test]
fn learned_clients_are_capped_and_the_longest_silent_goes_first() {
    let v = start();
    let first = learn(&v);
    std::thread::sleep(Duration::from_millis(300));
    let _others: Vec<UdpSocket> = (0..15).map(|_| learn(&v)).collect();
    assert!(listen(&first, Duration::from_millis(200)).0 > 0, "16 clients: the first still gets its stream");
    // The first is the longest silent of 17: dropped for the 17th.
    let last = learn(&v);
    listen(&first, Duration::from_millis(100));
    let (from_first, _) = listen(&first, Duration::from_millis(800));
    let (from_last, _) = listen(&last, Duration::from_millis(300));
    assert_eq!(from_first, 0, "the oldest idle client is no longer streamed to");
    assert!(from_last > 10, "the newest one is: {from_last}");
}

#[test]
fn a_datagram_over_2048_bytes_is_read_whole() {
    let v = start();
    let a = learn(&v);
    listen(&a, Duration::from_millis(100));
    let mut big = vec![0xAAu8; 3000];
    big.extend_from_slice(&param_read("PP_ZETA"));
    a.send(&big).unwrap();
    let (_, msgs) = listen(&a, Duration::from_millis(1000));
    assert_eq!(param_values(&msgs, "PP_ZETA"), 1, "the frame after 3000 bytes was read, not cut off");
}

fn command(cmd: m::MavCmd, param1: f32) -> Vec<u8> {
    frame(&m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        param1,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
}

/// Heartbeats every 0.5 s for `wait`, and what came back.
fn keep_company(s: &UdpSocket, wait: Duration) -> Vec<m::MavMessage> {
    let mut msgs = Vec::new();
    let end = Instant::now() + wait;
    while Instant::now() < end {
        s.send(&heartbeat()).unwrap();
        msgs.extend(listen(s, Duration::from_millis(500)).1);
    }
    msgs
}

fn armed(msgs: &[m::MavMessage]) -> Option<bool> {
    msgs.iter().rev().find_map(|x| match x {
        m::MavMessage::HEARTBEAT(h) if h.mavtype != m::MavType::MAV_TYPE_GCS => {
            Some(h.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
        }
        _ => None,
    })
}

fn stored_value(path: &std::path::Path, name: &str) -> Option<f32> {
    let bytes = std::fs::read(path).ok()?;
    let mut ps = common::param::ParamSet::default();
    ps.decode(&bytes)?;
    Some(ps.f32(common::param::find(name).expect("a parameter")))
}

#[test]
fn a_gain_set_while_armed_takes_effect_at_once_but_is_stored_only_once_disarmed() {
    let v = start();
    let s = learn(&v);
    // Aligned on the ground (1.5 s), then armed by command.
    keep_company(&s, Duration::from_secs(2));
    s.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0)).unwrap();
    assert_eq!(armed(&keep_company(&s, Duration::from_secs(1))), Some(true), "the vehicle armed");
    s.send(&frame(&m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
        param_value: 0.9,
        target_system: 1,
        target_component: 1,
        param_id: "PP_ZETA".into(),
        param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
    })))
    .unwrap();
    let msgs = keep_company(&s, Duration::from_millis(1500));
    let echoed = msgs.iter().rev().find_map(|x| match x {
        m::MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("PP_ZETA") => Some(p.param_value),
        _ => None,
    });
    assert_eq!(echoed, Some(0.9), "the new gain is in force in flight");
    assert_eq!(armed(&msgs), Some(true), "still armed");
    // A flash write stalls the Due's loop: the firmware stores only on the
    // ground, disarmed. The SITL vehicle must behave the same.
    assert_ne!(stored_value(&v.2, "PP_ZETA"), Some(0.9), "stored while armed");
    s.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0)).unwrap();
    let msgs = keep_company(&s, Duration::from_secs(1));
    assert_eq!(armed(&msgs), Some(false), "disarmed");
    assert_eq!(stored_value(&v.2, "PP_ZETA"), Some(0.9), "stored once disarmed");
}

#[test]
fn the_loop_reports_its_timing_once_a_second_as_the_firmware_does() {
    let v = start();
    let s = learn(&v);
    let msgs = keep_company(&s, Duration::from_millis(2500));
    let named = |name: &str| {
        msgs.iter()
            .filter_map(|x| match x {
                m::MavMessage::NAMED_VALUE_INT(n) if n.name.to_str() == Ok(name) => Some(n.value),
                _ => None,
            })
            .collect::<Vec<i32>>()
    };
    let (avg, max) = (named("LOOP_AVG"), named("LOOP_MAX"));
    assert!((2..=3).contains(&avg.len()), "LOOP_AVG once a second: {avg:?}");
    // A cycle of the host's loop takes microseconds, well inside its 10 ms.
    assert!(avg.iter().all(|&ns| ns > 0 && ns < 10_000_000), "{avg:?}");
    assert!(avg.iter().zip(&max).all(|(a, m)| a <= m), "{avg:?} {max:?}");
}

//! The vehicle through its MAVLink endpoint, in process: client frames in,
//! replies out, the simulated plant responding. No sockets: the endpoint is
//! sans-io, so these run as plain tests.

mod support;

use common::param::{self, PARAMS};
use mavlink::MavlinkVersion;
use mavlink::dialects::common as m;
use support::*;

#[test]
fn arming_is_refused_without_a_ground_station_and_says_why() {
    let mut b = Bench::new(true);
    b.run(150, |_| {});
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    b.run(1, |_| {});
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM), vec![m::MavResult::MAV_RESULT_DENIED]);
    assert!(b.texts().iter().any(|t| t.contains("no ground station")), "{:?}", b.texts());
    assert!(!b.sim.vehicle.core().armed());
}

#[test]
fn arming_before_alignment_is_temporarily_rejected() {
    let mut b = Bench::new(true);
    b.send(&heartbeat());
    b.run(5, |_| {});
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    b.run(1, |_| {});
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM), vec![m::MavResult::MAV_RESULT_TEMPORARILY_REJECTED]);
    assert!(b.texts().iter().any(|t| t.contains("not aligned")));
}

#[test]
fn a_positive_roll_setpoint_rolls_the_vehicle_right_side_down() {
    for ctrl in 0..4 {
        let mut b = Bench::new(true);
        b.send(&m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: ctrl as f32,
            target_system: 1,
            target_component: 1,
            param_id: "CTRL_TYPE".into(),
            param_type: m::MavParamType::MAV_PARAM_TYPE_INT32,
        }));
        b.take_off();
        let thrust = PARAMS[param::THR_HOVER.0].default / 10f32.to_radians().cos();
        b.run(100, |b| b.send(&attitude_target(10.0, 0.0, thrust)));
        let roll = b.roll_true_deg();
        assert!((roll - 10.0).abs() < 1.0, "controller {ctrl}: roll {roll} deg after 1 s");
        let right_arm = b.sim.plant.state().attitude.rotate([0.0, 1.0, 0.0]);
        assert!(right_arm[2] > 0.1, "right arm points down (NED z > 0): {right_arm:?}");
        // ATTITUDE reports the same physical sense.
        let reported = b.received.iter().rev().find_map(|x| match x {
            m::MavMessage::ATTITUDE(a) => Some(a.roll.to_degrees()),
            _ => None,
        });
        assert!((reported.unwrap() - 10.0).abs() < 1.5);
    }
}

#[test]
fn a_positive_pitch_setpoint_lifts_the_nose() {
    let mut b = Bench::new(false);
    b.take_off();
    b.run(80, |b| b.send(&attitude_target(0.0, 10.0, 0.28)));
    let nose = b.sim.plant.state().attitude.rotate([1.0, 0.0, 0.0]);
    assert!(nose[2] < -0.1, "nose up: {nose:?}");
}

#[test]
fn ground_station_loss_levels_descends_and_disarms() {
    let mut b = Bench::new(false);
    b.take_off();
    b.run(50, |b| b.send(&attitude_target(5.0, 0.0, 0.28)));
    // Setpoints keep coming but heartbeats stop: after 5 s the failsafe takes over.
    b.run(700, |b| b.send(&attitude_target(5.0, 0.0, 0.28)));
    assert!(b.texts().iter().any(|t| t.contains("ground station lost")), "{:?}", b.texts());
    let t = b.sim.vehicle.core().telemetry();
    assert!(t.failsafe.is_some());
    assert_eq!(t.setpoint.euler_rad[0], 0.0, "levelled");
    assert!(t.setpoint.thrust < PARAMS[param::THR_HOVER.0].default, "descending");
    assert!(b.roll_true_deg().abs() < 1.0);
    b.run(1100, |_| {});
    assert!(!b.sim.vehicle.core().armed(), "disarmed after the descent time");
    assert!(b.sim.plant.on_ground());
}

#[test]
fn disarm_in_flight_needs_low_thrust_or_the_kill_code() {
    let mut b = Bench::new(false);
    b.take_off();
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0));
    b.run(1, |b| b.send(&attitude_target(0.0, 0.0, 0.3)));
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).last(), Some(&m::MavResult::MAV_RESULT_DENIED));
    assert!(b.sim.vehicle.core().armed());
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0));
    b.run(1, |_| {});
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).last(), Some(&m::MavResult::MAV_RESULT_ACCEPTED));
    assert!(!b.sim.vehicle.core().armed());
    assert_eq!(b.sim.vehicle.core().telemetry().outputs.esc_pulse_us, [1000; 4], "motors stopped at once");
}

#[test]
fn param_set_applies_good_values_and_echoes_the_old_value_on_rejection() {
    let mut b = Bench::new(false);
    let set = |name: &str, value: f32, ty: m::MavParamType| {
        m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 0, // 0: any component
            param_id: name.into(),
            param_type: ty,
        })
    };
    let real = m::MavParamType::MAV_PARAM_TYPE_REAL32;
    b.send(&set("PP_OMEGA_N", 12.0, real));
    b.run(1, |_| {});
    assert_eq!(b.last_param("PP_OMEGA_N"), Some(12.0));
    for bad in [f32::NAN, f32::INFINITY, 100.0, -1.0] {
        b.send(&set("PP_OMEGA_N", bad, real));
        b.run(1, |_| {});
        assert_eq!(b.last_param("PP_OMEGA_N"), Some(12.0), "{bad} refused, old value echoed");
    }
    assert!(b.texts().iter().any(|t| t.contains("PP_OMEGA_N: value out of range")), "{:?}", b.texts());
    assert!(b.texts().iter().any(|t| t.contains("not finite")));
    b.send(&set("CTRL_TYPE", 1.5, real));
    b.send(&set("CTRL_TYPE", 2.0, m::MavParamType::MAV_PARAM_TYPE_REAL64));
    b.send(&set("NO_SUCH_PARAM", 1.0, real));
    b.run(1, |_| {});
    assert_eq!(b.last_param("CTRL_TYPE"), Some(0.0));
    assert!(b.texts().iter().any(|t| t.contains("must be an integer")));
    assert!(b.texts().iter().any(|t| t.contains("wrong parameter type")));
    assert!(b.texts().iter().any(|t| t.contains("unknown parameter 'NO_SUCH_PARAM'")));
    assert_eq!(b.sim.vehicle.params().f32(param::PP_OMEGA_N), 12.0);
    assert!(b.sim.vehicle.store_pending());
}

#[test]
fn controller_type_is_locked_while_armed() {
    let mut b = Bench::new(false);
    b.take_off();
    b.send(&m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
        param_value: 3.0,
        target_system: 1,
        target_component: 1,
        param_id: "CTRL_TYPE".into(),
        param_type: m::MavParamType::MAV_PARAM_TYPE_INT32,
    }));
    b.run(1, |b| b.send(&attitude_target(0.0, 0.0, 0.28)));
    assert_eq!(b.last_param("CTRL_TYPE"), Some(0.0));
    assert!(b.texts().iter().any(|t| t.contains("only while disarmed")));
}

#[test]
fn param_list_streams_every_parameter_once_with_stable_indices() {
    let mut b = Bench::new(false);
    b.send(&m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 }));
    b.run(20, |_| {});
    let mut seen = vec![0; PARAMS.len()];
    for x in &b.received {
        if let m::MavMessage::PARAM_VALUE(p) = x {
            assert_eq!(p.param_count as usize, PARAMS.len());
            assert_eq!(p.param_id.to_str().unwrap(), PARAMS[p.param_index as usize].name);
            seen[p.param_index as usize] += 1;
        }
    }
    assert!(seen.iter().all(|&n| n == 1), "{seen:?}");
}

#[test]
fn unknown_commands_are_acked_unsupported_and_requests_answered() {
    let mut b = Bench::new(false);
    // A command id outside the dialect still gets an answer.
    let mut raw = frame(&command(m::MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0), MavlinkVersion::V2);
    let hdr = 10;
    raw[hdr + 28..hdr + 30].copy_from_slice(&31000u16.to_le_bytes());
    let len = raw[1] as usize;
    let crc = mavlink::calculate_crc(&raw[1..hdr + len], <m::COMMAND_LONG_DATA as mavlink::MessageData>::EXTRA_CRC);
    raw[hdr + len..hdr + len + 2].copy_from_slice(&crc.to_le_bytes());
    b.sim.vehicle.receive(0, &raw);
    b.send(&command(m::MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0));
    b.send(&command(m::MavCmd::MAV_CMD_REQUEST_MESSAGE, 148.0, 0.0));
    b.send(&command(m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 50_000.0));
    b.run(100, |_| {});
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_NAV_TAKEOFF), vec![m::MavResult::MAV_RESULT_UNSUPPORTED]);
    let unknown_ack = b.raw.iter().find(|(id, p)| *id == 77 && p[..2] == 31000u16.to_le_bytes());
    assert_eq!(unknown_ack.map(|(_, p)| p[2]), Some(3), "command 31000 is ACKed UNSUPPORTED");
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_REQUEST_MESSAGE), vec![m::MavResult::MAV_RESULT_ACCEPTED]);
    assert!(b.received.iter().any(|x| matches!(x, m::MavMessage::AUTOPILOT_VERSION(_))));
    let attitudes = b.received.iter().filter(|x| matches!(x, m::MavMessage::ATTITUDE(_))).count();
    assert!((19..=21).contains(&attitudes), "20 Hz after SET_MESSAGE_INTERVAL: {attitudes}");
}

#[test]
fn rc_sticks_arm_by_gesture_fly_and_their_loss_triggers_the_failsafe() {
    let mut b = Bench::new(false);
    b.run(150, |b| b.send(&rc(1500, 1500, 1000, 1500)));
    assert!(!b.sim.vehicle.core().armed());
    // Throttle down, yaw right, held for a second: armed.
    b.run(110, |b| b.send(&rc(1500, 1500, 1000, 2000)));
    assert!(b.sim.vehicle.core().armed(), "{:?}", b.texts());
    // Throttle up and roll stick right: climbs and rolls right.
    b.run(100, |b| b.send(&rc(1500, 1500, 1330, 1500)));
    b.run(60, |b| b.send(&rc(1750, 1500, 1290, 1500)));
    let sp = b.sim.vehicle.core().telemetry().setpoint.euler_rad[0];
    assert!(sp > 0.2 && sp < 0.31, "half stick right: about half of ATT_ANG_MAX: {sp}");
    assert!(b.roll_true_deg() > 10.0);
    // The transmitter goes silent: RC loss after 0.5 s.
    b.run(60, |_| {});
    assert!(b.sim.vehicle.core().telemetry().failsafe.is_some());
    assert!(b.texts().iter().any(|t| t.contains("RC lost")), "{:?}", b.texts());
}

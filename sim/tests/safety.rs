//! The vehicle under faults and hostile input, in process on its MAVLink
//! endpoint with the simulated plant: setpoint-source failsafes and the
//! automatic disarms, RC input faster than real time, safety parameters in
//! flight, calibrations that would break the sticks, and a MAVLink 1 frame
//! on a MAVLink 2 link. Each test checks what the vehicle does physically
//! (levels, descends, disarms, stays disarmed), not only what it says.

mod support;

use common::airframe::Airframe;
use common::param::{self, ParamSet};
use fc::core::StepInput;
use fc::firmware::Firmware;
use fc::hal::{ByteLink, ImuReading};
use mavlink::dialects::common as m;
use mavlink::{MavlinkVersion, Message};
use support::*;

const HOVER: f32 = common::param::PARAMS[common::param::THR_HOVER.0].default;
const SAMPLE_US: u64 = 10_000;

fn heartbeats(b: &mut Bench) {
    if b.sim.time_us().is_multiple_of(500_000) {
        b.send(&heartbeat());
    }
}

fn armed(b: &Bench) -> bool {
    b.sim.vehicle.core().armed()
}

fn altitude_m(b: &Bench) -> f64 {
    -b.sim.plant.state().position_ned_m[2]
}

fn failsafe_since_us(b: &Bench) -> Option<u64> {
    b.sim.vehicle.core().telemetry().failsafe.map(|f| f.since_us)
}

/// Step until `done` or `max` samples; the vehicle time it became true.
fn run_until(b: &mut Bench, max: usize, each: impl Fn(&mut Bench), done: impl Fn(&Bench) -> bool) -> Option<u64> {
    for _ in 0..max {
        each(b);
        b.run(1, |_| {});
        if done(b) {
            return Some(b.sim.time_us());
        }
    }
    None
}

/// Aligned on the ground with a ground station, then armed by command.
fn armed_on_the_ground() -> Bench {
    let mut b = Bench::new(true);
    b.run(150, heartbeats);
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    b.run(1, |_| {});
    assert!(armed(&b), "{:?}", b.texts());
    b
}

fn param_set(b: &mut Bench, name: &str, value: f32) {
    b.send(&m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
    }));
    b.run(1, |_| {});
}

#[test]
fn rc_overrides_sent_faster_than_real_time_do_not_arm() {
    let mut b = Bench::new(true);
    b.run(150, heartbeats);
    // 200 frames of the arming gesture in one datagram, then 120 in two.
    let gesture = frame(&rc(1500, 1500, 1000, 2000), MavlinkVersion::V2);
    let burst: Vec<u8> = gesture.iter().copied().cycle().take(gesture.len() * 200).collect();
    let t0 = b.sim.time_us();
    b.sim.vehicle.receive(t0, &burst);
    b.run(1, |_| {});
    let half: Vec<u8> = gesture.iter().copied().cycle().take(gesture.len() * 60).collect();
    for _ in 0..2 {
        b.sim.vehicle.receive(b.sim.time_us(), &half);
    }
    b.run(5, |_| {});
    assert!(!armed(&b), "320 frames in 60 ms of vehicle time armed it");
    // Held on, one frame per sample, it arms 1 s of vehicle time after the
    // first frame was taken (the sample after the burst).
    let at = run_until(&mut b, 200, |b| b.send(&rc(1500, 1500, 1000, 2000)), armed).expect("arms when held");
    let held_us = at - t0;
    assert!((1_000_000..=1_020_000).contains(&held_us), "armed after {held_us} us of holding");
}

#[test]
fn offboard_setpoints_time_out_while_heartbeats_continue() {
    let mut b = Bench::new(true);
    b.take_off();
    // One setpoint of 15 deg at 0.35, then heartbeats only.
    b.send(&attitude_target(15.0, 0.0, 0.35));
    let last_setpoint_us = b.sim.time_us();
    let entered = run_until(&mut b, 300, heartbeats, |b| failsafe_since_us(b).is_some()).expect("failsafe");
    let delay_us = entered - last_setpoint_us;
    // COM_OF_LOSS_T = 1 s: not before it, by the first sample after it.
    assert!((1_000_000..=1_020_000).contains(&delay_us), "failsafe {delay_us} us after the last setpoint");
    assert!(b.texts().iter().any(|t| t.contains("setpoints lost")), "{:?}", b.texts());
    // It levels and descends on less than hover thrust.
    b.run(150, heartbeats);
    let roll = b.roll_true_deg();
    assert!(roll.abs() < 2.0, "levelled: roll {roll} deg");
    let sp = b.sim.vehicle.core().telemetry().setpoint;
    assert!(sp.thrust < HOVER, "descent thrust {}", sp.thrust);
    // Below hover thrust the climb it had stops and it comes down.
    let peak = std::cell::Cell::new(altitude_m(&b));
    let disarm = run_until(
        &mut b,
        1200,
        |b| {
            heartbeats(b);
            peak.set(peak.get().max(altitude_m(b)));
        },
        |b| !armed(b),
    )
    .expect("disarms");
    let peak = peak.get();
    assert!(altitude_m(&b) < peak - 1.0, "came down from {peak} m to {} m", altitude_m(&b));
    let descent_s = (disarm - entered) as f64 * 1e-6;
    assert!((descent_s - 10.0).abs() <= 0.011, "disarmed {descent_s} s into the descent");
}

#[test]
fn armed_with_no_setpoint_and_no_heartbeat_disarms_on_the_ground() {
    let mut b = armed_on_the_ground();
    b.send(&heartbeat());
    let last_heartbeat = b.sim.time_us();
    let disarm = run_until(&mut b, 800, |_| {}, |b| !armed(b)).expect("disarms");
    let after_s = (disarm - last_heartbeat) as f64 * 1e-6;
    // FS_GCS_TIMEOUT = 5 s; on the ground the failsafe disarms at once.
    assert!((5.0..=5.021).contains(&after_s), "disarmed {after_s} s after the last heartbeat");
    assert!(b.texts().iter().any(|t| t.contains("failsafe on the ground")), "{:?}", b.texts());
    let pulses = b.sim.vehicle.core().telemetry().outputs.esc_pulse_us;
    assert!(pulses.iter().all(|&p| p <= 1000), "motors stopped: {pulses:?}");
    assert!(altitude_m(&b) < 0.05, "it never left the ground");
}

#[test]
fn armed_on_the_ground_without_taking_off_disarms_after_com_disarm_prflt() {
    for prflt in [3.0f32, 10.0] {
        let mut b = Bench::new(true);
        b.run(150, heartbeats);
        param_set(&mut b, "COM_DISARM_PRFLT", prflt);
        b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        b.run(1, |_| {});
        let armed_at = b.sim.time_us();
        let disarm = run_until(&mut b, 1500, heartbeats, |b| !armed(b)).expect("disarms");
        let after_s = (disarm - armed_at) as f64 * 1e-6;
        assert!(after_s >= prflt as f64 - 0.011 && after_s <= prflt as f64 + 0.011, "{prflt}: after {after_s} s");
        assert!(b.texts().iter().any(|t| t.contains("no takeoff")), "{:?}", b.texts());
    }
}

#[test]
fn landing_disarms_after_com_disarm_land_and_never_in_the_air() {
    let mut b = Bench::new(true);
    b.take_off();
    b.run(100, |b| {
        b.send(&attitude_target(0.0, 0.0, 0.30));
        heartbeats(b);
    });
    assert!(altitude_m(&b) > 0.5, "flying at {} m", altitude_m(&b));
    // Throttle down: in the air it falls, armed; on the ground it disarms
    // COM_DISARM_LAND (2 s) after it comes to rest.
    let mut touchdown_us = None;
    for _ in 0..1000 {
        b.send(&attitude_target(0.0, 0.0, 0.0));
        heartbeats(&mut b);
        b.run(1, |_| {});
        if altitude_m(&b) > 0.02 {
            assert!(armed(&b), "disarmed in the air at {} m", altitude_m(&b));
        } else {
            touchdown_us.get_or_insert(b.sim.time_us());
        }
        if !armed(&b) {
            break;
        }
    }
    assert!(!armed(&b), "disarmed after landing");
    let after_s = (b.sim.time_us() - touchdown_us.expect("it landed")) as f64 * 1e-6;
    // 2 s at rest, after the touchdown settles (the IMU sees the impact).
    assert!((2.0..=2.5).contains(&after_s), "disarmed {after_s} s after touchdown");
    assert!(b.texts().iter().any(|t| t.contains("landed")), "{:?}", b.texts());
}

#[test]
fn a_falling_vehicle_is_not_taken_for_landed() {
    let mut b = Bench::new(true);
    b.take_off();
    b.run(150, |b| {
        b.send(&attitude_target(0.0, 0.0, 0.32));
        heartbeats(b);
    });
    // Thrust cut at altitude: every sample while above the ground, armed.
    let mut samples_in_air = 0;
    for _ in 0..400 {
        b.send(&attitude_target(0.0, 0.0, 0.0));
        heartbeats(&mut b);
        b.run(1, |_| {});
        if altitude_m(&b) > 0.05 {
            samples_in_air += 1;
            assert!(armed(&b), "disarmed in the air at {} m", altitude_m(&b));
        }
    }
    assert!(samples_in_air > 10, "it fell for a while: {samples_in_air} samples");
}

#[test]
fn safety_parameters_are_refused_while_armed_and_gains_are_not() {
    let mut b = Bench::new(true);
    b.take_off();
    for (name, value) in [
        ("RC_MAP_THR", 1.0),
        ("FS_GCS_ENABLE", 0.0),
        ("ARM_MAX_TILT", 90.0),
        ("RC_MIN_US", 1100.0),
        ("COM_OF_LOSS_T", 30.0),
        ("FS_DESC_TIME", 100.0),
    ] {
        let old = ParamSet::default().f32(param::find(name).unwrap());
        param_set(&mut b, name, value);
        assert_eq!(b.last_param(name), Some(old), "{name}: PARAM_VALUE echoes the old value");
        assert!(
            b.texts().iter().any(|t| t.starts_with(name) && t.contains("changes only while disarmed")),
            "{name}: {:?}",
            b.texts()
        );
        assert_eq!(b.sim.vehicle.params().f32(param::find(name).unwrap()), old, "{name} unchanged");
    }
    param_set(&mut b, "PP_OMEGA_N", 12.0);
    assert_eq!(b.last_param("PP_OMEGA_N"), Some(12.0), "gains stay tunable in flight");
    // Still flying on the failsafe it had.
    assert!(armed(&b));
}

#[test]
fn rc_calibrations_that_break_the_sticks_are_refused_and_the_old_one_flies() {
    let mut b = Bench::new(true);
    b.run(150, heartbeats);
    // MIN = MAX = 1500 would turn a 1500 us throttle into NaN.
    param_set(&mut b, "RC_MIN_US", 1500.0);
    param_set(&mut b, "RC_MAX_US", 1500.0);
    assert_eq!(b.last_param("RC_MAX_US"), Some(2000.0));
    // MIN 1450 / MAX 1550 / DZ 100 would reverse the roll stick.
    param_set(&mut b, "RC_MIN_US", 1450.0);
    param_set(&mut b, "RC_MAX_US", 1550.0);
    param_set(&mut b, "RC_DZ_US", 100.0);
    let ps = b.sim.vehicle.params();
    let cal = (ps.f32(param::RC_MIN_US), ps.f32(param::RC_MAX_US), ps.f32(param::RC_DZ_US));
    assert!(param::check_consistency(ps).is_ok(), "the calibration in force is a sound one: {cal:?}");
    assert!(b.texts().iter().any(|t| t.contains(">= 100 us")), "{:?}", b.texts());
    // The roll stick right still commands a roll right.
    let (_, max, _) = cal;
    b.send(&rc((max - 10.0) as u16, 1500, 1000, 1500));
    b.run(1, |_| {});
    let sp = b.sim.vehicle.core().telemetry().setpoint;
    assert!(sp.thrust.is_finite() && sp.euler_rad.iter().all(|v| v.is_finite()));
    assert!(sp.euler_rad[0] > 0.1, "roll right stick: roll setpoint {}", sp.euler_rad[0]);
}

/// A UART that keeps what the firmware sends.
struct Uart(Vec<u8>);

impl ByteLink for Uart {
    fn read(&mut self, _: &mut [u8]) -> usize {
        0
    }
    fn write(&mut self, data: &[u8]) -> usize {
        self.0.extend_from_slice(data);
        data.len()
    }
}

#[test]
fn a_mavlink1_frame_does_not_downgrade_a_mavlink2_link() {
    let mut fw = Firmware::new(&Airframe::quad_plus(), &[], Default::default());
    let mut uart = Uart(Vec::new());
    let level = ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -9.80665] };
    let t = std::cell::Cell::new(0);
    let sample = |fw: &mut Firmware, uart: &mut Uart| {
        t.set(t.get() + SAMPLE_US);
        fw.sample(&StepInput { time_us: t.get(), imu: Ok(level), rc: None, battery_pin_v: None });
        fw.transmit(uart);
    };
    fw.receive(0, &frame(&heartbeat(), MavlinkVersion::V2));
    sample(&mut fw, &mut uart);
    fw.receive(t.get(), &frame(&heartbeat(), MavlinkVersion::V1));
    uart.0.clear();
    for _ in 0..20 {
        sample(&mut fw, &mut uart);
    }
    let mut d = fc::link::framer::Decoder::default();
    let mut versions = Vec::new();
    d.push(&uart.0, |f| versions.push(f.version));
    assert!(versions.len() > 20, "telemetry flows: {}", versions.len());
    assert!(versions.iter().all(|v| *v == MavlinkVersion::V2), "every frame stays MAVLink 2");
    // A MAVLink 1 peer alone is still answered in MAVLink 1.
    let mut fw1 = Firmware::new(&Airframe::quad_plus(), &[], Default::default());
    fw1.receive(0, &frame(&heartbeat(), MavlinkVersion::V1));
    let mut uart1 = Uart(Vec::new());
    for _ in 0..20 {
        sample(&mut fw1, &mut uart1);
    }
    let mut d = fc::link::framer::Decoder::default();
    let mut v1 = 0;
    d.push(&uart1.0, |f| {
        if f.version == MavlinkVersion::V1 && m::MavMessage::parse(f.version, f.message_id, f.payload).is_ok() {
            v1 += 1;
        }
    });
    assert!(v1 > 20, "a MAVLink 1 peer gets MAVLink 1: {v1}");
}

#[test]
fn a_late_network_duplicate_of_an_older_param_set_does_not_revert_a_newer_value() {
    let mut b = Bench::new(true);
    b.run(10, heartbeats);
    let set = |value: f32, seq: u8| {
        let msg = m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: "PP_OMEGA_N".into(),
            param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let mut out = Vec::new();
        let h = mavlink::MavHeader { sequence: seq, ..GCS };
        mavlink::write_versioned_msg(&mut out, MavlinkVersion::V2, h, &msg).unwrap();
        out
    };
    let older = set(12.5, 10);
    let t = b.sim.time_us();
    b.sim.vehicle.receive(t, &older);
    b.sim.vehicle.receive(t, &set(13.0, 11));
    b.run(5, heartbeats);
    // The link delivers the first one again, late.
    let t = b.sim.time_us();
    b.sim.vehicle.receive(t, &older);
    b.run(5, heartbeats);
    assert_eq!(b.sim.vehicle.params().f32(param::PP_OMEGA_N), 13.0, "the newer value stays");
    // A sender's retry (a new sequence number) is applied.
    let t = b.sim.time_us();
    b.sim.vehicle.receive(t, &set(12.5, 12));
    b.run(1, |_| {});
    assert_eq!(b.sim.vehicle.params().f32(param::PP_OMEGA_N), 12.5);
}

fn motor_test(motor: f32, kind: f32, value: f32, timeout_s: f32) -> m::MavMessage {
    m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        param1: motor,
        param2: kind,
        param3: value,
        param4: timeout_s,
        command: m::MavCmd::MAV_CMD_DO_MOTOR_TEST,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn rotor_speeds(b: &Bench) -> [f64; 4] {
    b.sim.plant.state().rotor_speed_rad_s
}

/// MAV_CMD_DO_MOTOR_TEST spins the one rotor asked for, at the speed its
/// pulse gives, for its time and no longer; the vehicle stays on the
/// ground and disarmed; armed, or asked for an unsafe test, nothing spins.
#[test]
fn a_motor_test_spins_one_rotor_for_its_time_and_never_while_armed() {
    let mut b = Bench::new(false);
    b.run(150, heartbeats);
    let af = Airframe::quad_plus();
    // Motor 3 at 30 % for 1.5 s.
    b.send(&motor_test(3.0, 0.0, 30.0, 1.5));
    b.run(100, heartbeats);
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_DO_MOTOR_TEST), [m::MavResult::MAV_RESULT_ACCEPTED]);
    let w = rotor_speeds(&b);
    let want = (af.esc.thrust_n(300.0) / af.thrust_coeff_n_s2_rad2).sqrt();
    assert!((w[2] - want).abs() < 0.02 * want, "rotor 3 at {} rad/s, its pulse gives {want}", w[2]);
    assert_eq!([w[0], w[1], w[3]], [0.0; 3], "only rotor 3 spins: {w:?}");
    assert!(!armed(&b) && altitude_m(&b).abs() < 0.01, "on the ground, disarmed");
    assert_eq!(b.sim.vehicle.core().telemetry().outputs.esc_pulse_us, [1000, 1000, 1300, 1000]);
    // Past its 1.5 s the rotor runs down to rest.
    b.run(100, heartbeats);
    assert!(rotor_speeds(&b)[2] < 0.05 * want, "{:?}", rotor_speeds(&b));
    // A test at zero throttle stops one in progress.
    b.send(&motor_test(1.0, 1.0, 1500.0, 5.0));
    b.run(50, heartbeats);
    assert!(rotor_speeds(&b)[0] > 0.5 * want);
    b.send(&motor_test(1.0, 0.0, 0.0, 0.0));
    b.run(100, heartbeats);
    assert!(rotor_speeds(&b)[0] < 0.05 * want, "{:?}", rotor_speeds(&b));
    // Unsafe or malformed: refused, the reason said, nothing spins.
    let before = b.acks(m::MavCmd::MAV_CMD_DO_MOTOR_TEST).len();
    for bad in [motor_test(5.0, 0.0, 30.0, 1.0), motor_test(1.0, 0.0, 130.0, 1.0), motor_test(1.0, 0.0, 30.0, 60.0)] {
        b.send(&bad);
        b.run(20, heartbeats);
    }
    let acks = b.acks(m::MavCmd::MAV_CMD_DO_MOTOR_TEST);
    assert!(acks[before..].iter().all(|r| *r == m::MavResult::MAV_RESULT_DENIED), "{acks:?}");
    assert!(b.texts().iter().any(|t| t.contains("motor is 1 to 4")), "{:?}", b.texts());
    assert!(rotor_speeds(&b).iter().all(|w| *w < 1e-6), "{:?}", rotor_speeds(&b));
    // Armed: refused; a test running when the vehicle arms ends.
    b.send(&motor_test(2.0, 0.0, 20.0, 5.0));
    b.run(20, heartbeats);
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    b.run(1, heartbeats);
    assert!(armed(&b), "{:?}", b.texts());
    let pulses = b.sim.vehicle.core().telemetry().outputs.esc_pulse_us;
    assert!(pulses.iter().all(|p| *p == pulses[0]), "the law's pulses, the same on every rotor at rest: {pulses:?}");
    // (A request equal to the last is a retry, answered as it was: another.)
    b.send(&motor_test(2.0, 0.0, 25.0, 5.0));
    b.run(5, heartbeats);
    assert_eq!(b.acks(m::MavCmd::MAV_CMD_DO_MOTOR_TEST).last(), Some(&m::MavResult::MAV_RESULT_DENIED));
    assert!(b.texts().iter().any(|t| t.contains("refused: armed")));
}

fn rc6(throttle: u16, yaw: u16, ch5: u16, ch6: u16) -> m::MavMessage {
    match rc(1500, 1500, throttle, yaw) {
        m::MavMessage::RC_CHANNELS_OVERRIDE(mut d) => {
            (d.chan5_raw, d.chan6_raw) = (ch5, ch6);
            m::MavMessage::RC_CHANNELS_OVERRIDE(d)
        }
        _ => unreachable!(),
    }
}

/// RC_MAP_KILL on channel 5: up in flight, the vehicle disarms at once and
/// falls (the rotors stop); while it stays up the stick gesture does not
/// arm; down again, it does. RC_MAP_CTRL on channel 6: its thirds pick
/// pole placement, LQR, robust LQR, only while disarmed.
#[test]
fn the_kill_switch_stops_the_rotors_in_flight_and_the_controller_switch_waits_for_the_ground() {
    let mut b = Bench::new(false);
    b.run(150, heartbeats);
    param_set(&mut b, "RC_MAP_KILL", 5.0);
    param_set(&mut b, "RC_MAP_CTRL", 6.0);
    let ctrl = |b: &Bench| b.sim.vehicle.params().i32(param::CTRL_TYPE);
    // Disarmed: the switch's high third sets the robust LQR at once.
    b.run(5, |b| b.send(&rc6(1000, 1500, 1000, 1900)));
    assert_eq!(ctrl(&b), param::controller::ROBUST_LQR);
    assert_eq!(b.last_param("CTRL_TYPE"), Some(param::controller::ROBUST_LQR as f32), "echoed as PARAM_VALUE");
    b.run(5, |b| b.send(&rc6(1000, 1500, 1000, 1500)));
    assert_eq!(ctrl(&b), param::controller::LQR);
    // Kill up: the gesture does not arm, and says why; down, it arms.
    b.run(150, |b| b.send(&rc6(1000, 2000, 1950, 1500)));
    assert!(!armed(&b));
    assert!(b.texts().iter().any(|t| t == "Arming denied: kill switch on"), "{:?}", b.texts());
    b.run(20, |b| b.send(&rc6(1000, 1500, 1000, 1500)));
    run_until(&mut b, 200, |b| b.send(&rc6(1000, 2000, 1000, 1500)), armed).expect("the gesture arms");
    b.run(150, |b| b.send(&rc6(1600, 1500, 1000, 1500)));
    assert!(altitude_m(&b) > 0.5, "climbed: {}", altitude_m(&b));
    // The controller switch moved in flight: nothing changes until the disarm.
    b.run(20, |b| b.send(&rc6(1600, 1500, 1000, 1100)));
    assert_eq!(ctrl(&b), param::controller::LQR);
    // Kill: disarmed in the same sample, the rotors run down, and it is in
    // free fall: its downward speed grows at nearly g.
    let v_down = |b: &Bench| b.sim.plant.state().velocity_ned_m_s[2];
    let before = v_down(&b);
    b.run(1, |b| b.send(&rc6(1600, 1500, 1950, 1100)));
    assert!(!armed(&b), "{:?}", b.texts());
    assert!(b.texts().iter().any(|t| t == "Disarmed: kill switch"), "{:?}", b.texts());
    b.run(50, |b| b.send(&rc6(1000, 1500, 1950, 1100)));
    assert!(rotor_speeds(&b).iter().all(|w| *w < 50.0), "{:?}", rotor_speeds(&b));
    let gained = v_down(&b) - before;
    assert!(gained > 0.8 * 9.81 * 0.51, "falling: {gained} m/s gained downward in 0.51 s");
    // Disarmed now: the controller switch's low third takes effect.
    assert_eq!(ctrl(&b), param::controller::POLE_PLACEMENT);
    // A switch on a stick's channel is refused.
    b.send(&m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
        param_value: 3.0,
        target_system: 1,
        target_component: 1,
        param_id: "RC_MAP_KILL".into(),
        param_type: m::MavParamType::MAV_PARAM_TYPE_INT32,
    }));
    b.run(2, |_| {});
    assert_eq!(b.sim.vehicle.params().i32(param::RC_MAP_KILL), 5);
}

/// A 4S pack near its end, run down by the hover current: the vehicle
/// warns at BAT_LOW_V, then at BAT_CRIT_V levels, descends and disarms, as
/// the other failsafes do; SYS_STATUS and BATTERY_STATUS carry the pack's
/// voltage, current and charge all along; disarmed, arming is refused.
#[test]
fn a_battery_run_down_in_flight_warns_then_levels_descends_and_disarms() {
    // 16 % of 300 mAh: about 19 s of hover left.
    let pack = common::plant::PackSpec { charge: 0.16, capacity_mah: 300.0, ..common::plant::PackSpec::default() };
    let mut b = Bench::with_battery(false, pack);
    b.take_off();
    let hover = |b: &mut Bench| {
        b.send(&attitude_target(5.0, 0.0, HOVER));
        heartbeats(b);
    };
    let low = run_until(&mut b, 6000, hover, |b| b.texts().iter().any(|t| t == "Battery low")).expect("a warning");
    assert!(armed(&b), "a warning only");
    let v_low = b.sim.plant.battery_voltage_v();
    assert!(v_low < 14.1, "the pack at {v_low} V when it warned");
    let failsafe = run_until(&mut b, 6000, hover, |b| failsafe_since_us(b).is_some()).expect("the failsafe");
    assert!(failsafe > low);
    assert!(b.texts().iter().any(|t| t.contains("battery critical")), "{:?}", b.texts());
    // Level (the 5 deg roll setpoint is dropped) and below hover thrust:
    // the climb it had stops and it comes down.
    b.run(150, hover);
    assert!(b.roll_true_deg().abs() < 1.0, "levels: roll {} deg", b.roll_true_deg());
    assert!(b.sim.vehicle.core().telemetry().setpoint.thrust < HOVER);
    let peak = std::cell::Cell::new(altitude_m(&b));
    let track = |b: &mut Bench| {
        hover(b);
        peak.set(peak.get().max(altitude_m(b)));
    };
    run_until(&mut b, 2000, track, |b| !armed(b)).expect("disarms");
    assert!(altitude_m(&b) < peak.get() - 1.0, "came down from {} m to {} m", peak.get(), altitude_m(&b));
    // The messages carried it: voltage in mV, current in cA, charge in %.
    let sys: Vec<_> = b
        .received
        .iter()
        .filter_map(|m| match m {
            m::MavMessage::SYS_STATUS(s) => Some((s.voltage_battery, s.current_battery, s.battery_remaining)),
            _ => None,
        })
        .collect();
    // Unknown only until the first reading (the monitor runs at 10 Hz).
    assert!(sys.iter().skip(1).all(|(v, _, r)| *v != u16::MAX && *r >= 0), "{sys:?}");
    assert!(sys.iter().any(|(_, i, _)| (700..1200).contains(i)), "about 9 A in hover: {sys:?}");
    let status = b.received.iter().rev().find_map(|m| match m {
        m::MavMessage::BATTERY_STATUS(s) => Some(s.clone()),
        _ => None,
    });
    let status = status.expect("BATTERY_STATUS streams");
    assert!(status.current_consumed > 0 && status.voltages[0] < 13_500, "{status:?}");
    // On the ground, critical: arming is refused, and says why.
    b.run(50, heartbeats);
    b.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    b.run(2, heartbeats);
    assert!(!armed(&b));
    assert!(b.texts().iter().any(|t| t == "Arming denied: battery critical"), "{:?}", b.texts());
}

/// Raw gains (CTRL_TYPE 6): the thesis's way of flying gains designed
/// elsewhere. The pole-placement gains given as RAW_K* fly a 10 deg roll
/// step; a gain whose closed loop on the model is unstable is refused in
/// flight, naming its pole, and the vehicle flies on with the old gains.
#[test]
fn raw_gains_fly_and_an_unstable_upload_is_refused_with_the_old_gains_in_force() {
    let mut b = Bench::new(false);
    b.run(150, heartbeats);
    param_set(&mut b, "CTRL_TYPE", param::controller::RAW as f32);
    assert_eq!(b.sim.vehicle.params().i32(param::CTRL_TYPE), param::controller::RAW, "{:?}", b.texts());
    b.take_off();
    let roll_right = |b: &mut Bench| {
        b.send(&attitude_target(10.0, 0.0, HOVER));
        heartbeats(b);
    };
    b.run(150, roll_right);
    assert!((b.roll_true_deg() - 10.0).abs() < 1.0, "rolled right to 10 deg: {}", b.roll_true_deg());
    // The pitch angle gain of the wrong sign: refused, the pole named.
    let before = b.sim.vehicle.params().f32(param::RAW_K23);
    param_set(&mut b, "RAW_K23", -5.0);
    assert_eq!(b.sim.vehicle.params().f32(param::RAW_K23), before);
    let why = b.texts().into_iter().find(|t| t.contains("unstable")).expect("a STATUSTEXT says why");
    assert!(why.contains("RAW_K23") && why.contains("pitch"), "{why}");
    assert!(b.raw.iter().any(|(id, _)| *id == 345), "PARAM_ERROR");
    // Still on the old gains: it holds 10 deg of roll and level pitch.
    b.run(200, roll_right);
    assert!((b.roll_true_deg() - 10.0).abs() < 1.0, "{}", b.roll_true_deg());
    let pitch = b.sim.plant.state().attitude.to_euler().pitch_rad.to_degrees();
    assert!(pitch.abs() < 1.0, "pitch {pitch} deg");
    // A stable change is taken in flight: a softer roll rate gain.
    param_set(&mut b, "RAW_K12", 0.7);
    assert_eq!(b.sim.vehicle.params().f32(param::RAW_K12), 0.7);
}

/// The yaw pair's ESC pulses, (1 + 3) - (2 + 4) [us].
fn yaw_pair_us(p: [f64; 4]) -> f64 {
    p[0] + p[2] - p[1] - p[3]
}

#[test]
fn a_fast_yaw_loop_bangs_the_escs_without_the_spin_up_filter_and_flies_smoothly_with_it() {
    use sim::fly::fly;
    use sim::scenario::Scenario;
    // Poles at 13 rad/s on every axis, a 10 deg roll step, noise off.
    let mut sc = Scenario::built_in("step-roll").unwrap();
    sc.sensor_noise = false;
    let fast = |jr: f32| {
        let mut ps = ParamSet::default();
        ps.set(param::PP_OMEGA_N, 13.0).unwrap();
        ps.set(param::MDL_JR, jr).unwrap();
        fly(Airframe::quad_plus(), &sc, ps).unwrap()
    };
    let at_a_limit = |f: &sim::fly::Flight| {
        f.samples[100..].iter().filter(|s| s.esc_pulse_us.iter().any(|&p| p <= 1000.0 || p >= 2000.0)).count()
    };
    // The vehicle's model without the rotors' inertia (MDL_JR 0): no filter,
    // and the check sees no spin-up to refuse. The plant's rotors have it:
    // every other sample the ESCs go from one limit to the other in pairs.
    let bare = fast(0.0);
    assert!(at_a_limit(&bare) > 800, "{} of 900 samples at a limit", at_a_limit(&bare));
    let flips = bare.samples[100..]
        .windows(2)
        .filter(|w| yaw_pair_us(w[0].esc_pulse_us) * yaw_pair_us(w[1].esc_pulse_us) < 0.0);
    assert!(flips.count() > 800, "the yaw pair flips every sample");
    // With its inertia in the model, the filter: the same poles fly the step.
    let filtered = fast(1.0e-4);
    assert_eq!(at_a_limit(&filtered), 0);
    let swing = filtered.samples[100..]
        .windows(2)
        .map(|w| (yaw_pair_us(w[1].esc_pulse_us) - yaw_pair_us(w[0].esc_pulse_us)).abs());
    assert!(swing.fold(0.0, f64::max) < 60.0, "no sample-rate swing of the yaw pair");
    let roll = filtered.metrics[0];
    assert!(roll.settling_time_s.is_some_and(|s| s < 0.6) && roll.overshoot_pct.unwrap() < 5.0, "{roll:?}");
    let yaw_deg = filtered.samples.iter().map(|s| s.true_attitude_rad[2].to_degrees().abs()).fold(0.0, f64::max);
    assert!(yaw_deg < 0.5, "the heading holds: {yaw_deg} deg");
}

#[test]
fn a_law_the_motors_lag_makes_unstable_is_refused_in_flight_and_the_old_one_holds() {
    let mut b = Bench::new(false);
    b.run(150, heartbeats);
    b.take_off();
    let roll_right = |b: &mut Bench| {
        b.send(&attitude_target(10.0, 0.0, HOVER));
        heartbeats(b);
    };
    // Lightly damped poles, still stable at 10 rad/s on 30 ms motors.
    param_set(&mut b, "PP_ZETA", 0.3);
    assert_eq!(b.sim.vehicle.params().f32(param::PP_ZETA), 0.3, "{:?}", b.texts());
    b.run(200, roll_right);
    // At 40 rad/s they are past what the motors allow: refused, the axis named.
    param_set(&mut b, "PP_OMEGA_N", 40.0);
    assert_eq!(b.sim.vehicle.params().f32(param::PP_OMEGA_N), 10.0);
    let why = b.texts().into_iter().find(|t| t.contains("unstable")).expect("a STATUSTEXT says why");
    assert!(why.contains("PP_OMEGA_N") && why.contains("roll"), "{why}");
    assert!(b.raw.iter().any(|(id, _)| *id == 345), "PARAM_ERROR");
    // On the old law it holds the 10 deg.
    let mut worst = 0.0f64;
    b.run(200, |b| {
        roll_right(b);
        worst = worst.max((b.roll_true_deg() - 10.0).abs());
    });
    assert!(worst < 1.5, "held within {worst} deg");
    // What the check stood between: told its motors are a third as slow as
    // they are (MDL_TAU_M 10 ms), the vehicle takes the poles, and on the
    // real motors the roll swings wider every tenth of a second until the
    // ESCs reach their limits.
    param_set(&mut b, "MDL_TAU_M", 0.01);
    param_set(&mut b, "PP_OMEGA_N", 40.0);
    assert_eq!(b.sim.vehicle.params().f32(param::PP_OMEGA_N), 40.0);
    let mut swings = Vec::new();
    let mut at_limit = false;
    while swings.len() < 20 && !at_limit {
        let mut peak = 0.0f64;
        b.run(10, |b| {
            roll_right(b);
            peak = peak.max(b.sim.plant.state().rate_frd_rad_s[0].abs().to_degrees());
            let p = b.sim.vehicle.core().telemetry().outputs.esc_pulse_us;
            at_limit |= p.iter().any(|&p| p <= 1000 || p >= 2000);
        });
        swings.push(peak);
    }
    assert!(at_limit && swings.last().unwrap() > &(20.0 * swings[0].max(0.1)), "roll rate peaks {swings:?} deg/s");
}

//! Every input path moves the vehicle its way: MANUAL_CONTROL's x, y, z and
//! r and SET_ATTITUDE_TARGET's roll and pitch on both airframes (flown on
//! their plants); on both airframes' cores, each RC stick with the default
//! mapping and remapped, the dead band at several widths, the arm and
//! disarm gestures, and each arming refusal (the vehicle stays disarmed,
//! motors stopped).

mod support;

use common::frame::Quat;
use common::param::{self as p, ParamSet};
use common::plant::tiltrotor::TiltAirframe;
use common::plant::{ImuSpec, PlantConfig};
use fc::commander::arming::ArmRefusal;
use fc::commander::failsafe::FailsafeReason;
use fc::core::CoreEvent;
use fc::hal::{ImuReading, RcFrame};
use fc::link::framer::MAX_FRAME_LEN;
use fc::link::outbound::Encoder;
use fc::vehicle::{Vehicle, VehicleConfig};
use mavlink::MavlinkVersion;
use mavlink::dialects::common as m;
use sim::board::{Board, Sim, TiltSim};
use sim::fly_tilt::{SHIPPED_GAIN_TABLE, gain_table_from_json};
use support::rig::{self, BOTH, Feed, Frame, Rig};
use support::{attitude_target, command, frame, heartbeat};

/// Either airframe on its plant, driven through its MAVLink endpoint.
enum Craft {
    Plus(Box<Sim>),
    Tilt(Box<TiltSim>),
}

impl Craft {
    fn new(tilt: bool) -> Self {
        let plant = PlantConfig { imu: ImuSpec { noisy: false, ..ImuSpec::default() }, ..PlantConfig::default() };
        let cfg = VehicleConfig::default();
        if tilt {
            let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
            let mut ps = ParamSet::default();
            ps.set(p::CTRL_TYPE, p::controller::SCHEDULED as f32).unwrap();
            Craft::Tilt(Box::new(TiltSim::new(TiltAirframe::quad_tilt(), &table, &plant, ps, cfg).unwrap()))
        } else {
            let af = common::airframe::Airframe::quad_plus();
            Craft::Plus(Box::new(Sim::new(af, plant, ParamSet::default(), cfg).unwrap()))
        }
    }

    fn vehicle(&mut self) -> &mut Vehicle {
        match self {
            Craft::Plus(s) => &mut s.vehicle,
            Craft::Tilt(s) => &mut s.vehicle,
        }
    }

    fn time_us(&self) -> u64 {
        match self {
            Craft::Plus(s) => s.time_us(),
            Craft::Tilt(s) => s.time_us(),
        }
    }

    /// True roll, pitch, yaw (FRD/NED) in degrees.
    fn attitude_deg(&self) -> [f64; 3] {
        let e = match self {
            Craft::Plus(s) => s.plant.state().attitude.to_euler(),
            Craft::Tilt(s) => s.plant.state().attitude.to_euler(),
        };
        [e.roll_rad.to_degrees(), e.pitch_rad.to_degrees(), e.yaw_rad.to_degrees()]
    }

    /// The true attitude (FRD to NED).
    fn attitude(&self) -> Quat<f64> {
        match self {
            Craft::Plus(s) => s.plant.state().attitude,
            Craft::Tilt(s) => s.plant.state().attitude,
        }
    }

    fn send(&mut self, msg: &m::MavMessage) {
        let t = self.time_us();
        self.vehicle().receive(t, &frame(msg, MavlinkVersion::V2));
    }

    fn run(&mut self, samples: usize, each: impl Fn(&mut Self)) {
        let mut out = [0u8; MAX_FRAME_LEN];
        let mut enc = Encoder::default();
        for _ in 0..samples {
            each(self);
            if self.time_us().is_multiple_of(500_000) {
                self.send(&heartbeat());
            }
            match self {
                Craft::Plus(s) => drop(s.step()),
                Craft::Tilt(s) => drop(s.step()),
            }
            let v = self.vehicle();
            while let Some(msg) = v.pop() {
                v.encode(&msg, &mut enc, &mut out);
            }
        }
    }
}

fn manual(x: i16, y: i16, z: i16, r: i16) -> m::MavMessage {
    m::MavMessage::MANUAL_CONTROL(m::MANUAL_CONTROL_DATA { x, y, z, r, target: 1, ..Default::default() })
}

/// Aligned, armed on MANUAL_CONTROL, and climbing on its z.
fn airborne(tilt: bool) -> Craft {
    let mut c = Craft::new(tilt);
    c.run(200, |c| c.send(&manual(0, 0, 0, 0)));
    c.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    c.run(1, |c| c.send(&manual(0, 0, 0, 0)));
    assert!(c.vehicle().core().armed());
    c.run(100, |c| c.send(&manual(0, 0, 330, 0)));
    c
}

#[test]
fn manual_control_moves_both_airframes_the_way_of_each_stick() {
    for tilt in [false, true] {
        // (x, y, r), axis, expected sign: y rolls right side down, x
        // forward lowers the nose, r turns the nose right.
        for (x, y, r, axis, sign, what) in [
            (0, 400, 0, 0, 1.0, "y right: roll right"),
            (0, -400, 0, 0, -1.0, "y left: roll left"),
            (400, 0, 0, 1, -1.0, "x forward: nose down"),
            (-400, 0, 0, 1, 1.0, "x back: nose up"),
            (0, 0, 300, 2, 1.0, "r right: nose right"),
            (0, 0, -300, 2, -1.0, "r left: nose left"),
        ] {
            let mut c = airborne(tilt);
            let before = c.attitude_deg()[axis];
            c.run(60, |c| c.send(&manual(x, y, 300, r)));
            let moved = c.attitude_deg()[axis] - before;
            assert!(moved * sign > 3.0, "{}: {what}, moved {moved} deg", if tilt { "quad-tilt" } else { "quad-plus" });
        }
        // z: more thrust climbs, less descends.
        let mut c = airborne(tilt);
        let thrust = |c: &mut Craft| c.vehicle().core().telemetry().setpoint.thrust;
        c.run(1, |c| c.send(&manual(0, 0, 600, 0)));
        assert!((thrust(&mut c) - 0.6).abs() < 1e-6, "z 600 is thrust 0.6");
        c.run(1, |c| c.send(&manual(0, 0, -500, 0)));
        assert_eq!(thrust(&mut c), 0.0, "negative z is no thrust, never reverse");
    }
}

#[test]
fn set_attitude_target_raises_the_nose_and_rolls_both_airframes_its_way() {
    // The tilt quad's law works in the document's z-up frame, where theta is
    // minus FRD pitch: a positive FRD pitch must still raise the nose.
    // Measured on the body: the nose's (body x's) height and the right
    // side's (body y's) depth in NED.
    let nose_height = |c: &Craft| -c.attitude().rotate([1.0, 0.0, 0.0])[2];
    let right_side_depth = |c: &Craft| c.attitude().rotate([0.0, 1.0, 0.0])[2];
    for tilt in [false, true] {
        let name = if tilt { "quad-tilt" } else { "quad-plus" };
        // (roll, pitch) in deg, and which way the nose rises and the right
        // side goes down.
        for (roll, pitch, nose_up, right_down, what) in [
            (0.0, 10.0, 1.0, 0.0, "pitch up"),
            (0.0, -10.0, -1.0, 0.0, "pitch down"),
            (10.0, 0.0, 0.0, 1.0, "roll right"),
            (-10.0, 0.0, 0.0, -1.0, "roll left"),
        ] {
            let mut c = airborne(tilt);
            let sp = attitude_target(roll, pitch, 0.3);
            // The tilt quad's law is the slower (a time constant near 1 s).
            c.run(300, |c| c.send(&sp));
            let (nose, right) = (nose_height(&c), right_side_depth(&c));
            // By at least sin 5 deg the way asked, level on the other axis.
            let sin5 = 5f64.to_radians().sin();
            for (moved, way, axis) in [(nose, nose_up, "nose height"), (right, right_down, "right side depth")] {
                let ok = if way == 0.0 { moved.abs() < 0.1 * sin5 } else { moved * way > sin5 };
                assert!(ok, "{name}: {what}, {axis} {moved} (of a unit body axis, NED)");
            }
            let e = c.attitude_deg();
            let want = [roll as f64, pitch as f64];
            assert!((0..2).all(|k| (e[k] - want[k]).abs() < 2.0), "{name}: {what} settles there: {e:?}");
        }
    }
}

fn rc_frame(ch: &[(usize, u16)]) -> RcFrame {
    let mut f = RcFrame { pulses_us: [1500, 1500, 1000, 1500, 1500, 1500] };
    for &(i, v) in ch {
        f.pulses_us[i] = v;
    }
    f
}

/// The setpoint one RC frame gives: roll, pitch (rad), thrust, yaw rate (rad/s).
fn rc_setpoint(r: &mut Rig, f: RcFrame) -> [f32; 4] {
    r.step(Feed { rc: Some(f), ..Feed::default() });
    let sp = r.core.telemetry().setpoint;
    [sp.euler_rad[0], sp.euler_rad[1], sp.thrust, sp.rate_frd_rad_s[2]]
}

#[test]
fn each_rc_stick_and_its_remapping_commands_its_own_axis_on_both_airframes() {
    // Default mapping: channels 1-4 are roll, pitch, throttle, yaw; then
    // remapped to yaw, throttle, pitch, roll on channels 1-4.
    for frame in BOTH {
        for (map, [roll_ch, pitch_ch, thr_ch, yaw_ch]) in
            [([1.0, 2.0, 3.0, 4.0], [0, 1, 2, 3]), ([4.0, 3.0, 2.0, 1.0], [3, 2, 1, 0])]
        {
            let mut r = Rig::of(
                frame,
                &[
                    (p::RC_MAP_ROLL, map[0]),
                    (p::RC_MAP_PITCH, map[1]),
                    (p::RC_MAP_THR, map[2]),
                    (p::RC_MAP_YAW, map[3]),
                ],
            );
            let centred = |extra: &[(usize, u16)]| {
                let mut all = vec![(roll_ch, 1500), (pitch_ch, 1500), (thr_ch, 1000), (yaw_ch, 1500)];
                all.extend_from_slice(extra);
                rc_frame(&all)
            };
            let s = rc_setpoint(&mut r, centred(&[(roll_ch, 1800)]));
            assert!(s[0] > 0.1 && s[1] == 0.0 && s[3] == 0.0, "{frame:?} {map:?} roll stick right: {s:?}");
            let s = rc_setpoint(&mut r, centred(&[(roll_ch, 1200)]));
            assert!(s[0] < -0.1, "{frame:?} {map:?} roll stick left: {s:?}");
            // A pitch stick pushed forward (a longer pulse) lowers the nose.
            let s = rc_setpoint(&mut r, centred(&[(pitch_ch, 1800)]));
            assert!(s[1] < -0.1 && s[0] == 0.0, "{frame:?} {map:?} pitch stick forward: {s:?}");
            let s = rc_setpoint(&mut r, centred(&[(pitch_ch, 1200)]));
            assert!(s[1] > 0.1, "{frame:?} {map:?} pitch stick back raises the nose: {s:?}");
            let s = rc_setpoint(&mut r, centred(&[(thr_ch, 1750)]));
            assert!((s[2] - 0.75).abs() < 1e-3, "{frame:?} {map:?} throttle at 1750 us: {s:?}");
            let s = rc_setpoint(&mut r, centred(&[(yaw_ch, 1800)]));
            assert!(s[3] > 0.1 && s[0] == 0.0, "{frame:?} {map:?} yaw stick right: {s:?}");
            // Inside the dead band (10 us): nothing.
            let s = rc_setpoint(&mut r, centred(&[(roll_ch, 1509), (pitch_ch, 1491), (yaw_ch, 1505)]));
            assert_eq!([s[0], s[1], s[3]], [0.0, 0.0, 0.0], "{frame:?} {map:?} dead band: {s:?}");
            let s = rc_setpoint(&mut r, centred(&[(roll_ch, 1520)]));
            assert!(s[0] > 0.0, "{frame:?} {map:?} just past the dead band: {s:?}");
        }
    }
}

#[test]
fn rc_dz_us_sets_the_dead_band_of_each_centred_stick() {
    for frame in BOTH {
        for dz in [25u16, 80] {
            let mut r = Rig::of(frame, &[(p::RC_DZ_US, dz as f32)]);
            // Roll, pitch and yaw (channels 1, 2, 4), each way: the
            // setpoint's sign for a longer pulse (pitch forward is nose down).
            for (ch, axis, longer) in [(0, 0, 1.0f32), (1, 1, -1.0), (3, 3, 1.0)] {
                for side in [1i32, -1] {
                    let at = |off: u16| (1500 + side * off as i32) as u16;
                    for off in [dz - 1, dz] {
                        let s = rc_setpoint(&mut r, rc_frame(&[(ch, at(off))]));
                        assert_eq!(s[axis], 0.0, "{frame:?} RC_DZ_US {dz}: channel {} at {} us", ch + 1, at(off));
                    }
                    let s = rc_setpoint(&mut r, rc_frame(&[(ch, at(dz + 1))]));
                    assert!(
                        s[axis] * longer * side as f32 > 0.0,
                        "{frame:?} RC_DZ_US {dz}: channel {} at {} us just outside gives {s:?}",
                        ch + 1,
                        at(dz + 1)
                    );
                    // The other centred axes stay at zero.
                    assert!((0..4).filter(|&k| k != axis && k != 2).all(|k| s[k] == 0.0), "{s:?}");
                }
            }
        }
    }
}

/// Disarmed: ESCs stopped, and the tilt quad's rotors upright.
fn assert_stopped(r: &Rig, frame: Frame, what: &str) {
    let out = r.core.telemetry().outputs;
    assert!(out.esc_pulse_us.iter().all(|&p| p <= 1000), "{frame:?} {what}: motors stopped {:?}", out.esc_pulse_us);
    if frame == Frame::Tilt {
        assert_eq!(out.servo_pulse_us, [1500; 4], "{frame:?} {what}: rotors upright");
    }
}

#[test]
fn the_stick_gestures_arm_and_disarm_both_airframes() {
    for frame in BOTH {
        let mut r = Rig::of(frame, &[]);
        let arm = Feed { rc: Some(rc_frame(&[(3, 2000)])), ..Feed::default() };
        let at = r.until(arm, 3.0, |c| c.armed()).expect("throttle low, yaw right arms");
        assert!(r.core.armed());
        let disarm = Feed { rc: Some(rc_frame(&[(3, 1000)])), ..Feed::default() };
        let off = r.until(disarm, 3.0, |c| !c.armed()).expect("throttle low, yaw left disarms");
        assert!(off - at >= 1_000_000);
        assert_stopped(&r, frame, "disarmed by the sticks");
    }
}

#[test]
fn each_arming_refusal_keeps_the_vehicle_disarmed_with_its_motors_stopped() {
    let hb = Feed { heartbeat: true, ..Feed::default() };
    for frame in BOTH {
        let check = |r: &mut Rig, want: ArmRefusal| {
            assert_eq!(r.core.arm(r.t_us), Err(want), "{frame:?}");
            r.step(Feed::default());
            assert!(!r.core.armed());
            assert_stopped(r, frame, &format!("{want:?}"));
        };
        // No ground station and no RC.
        let mut r = Rig::of(frame, &[]);
        for _ in 0..600 {
            r.step(Feed::default());
        }
        check(&mut r, ArmRefusal::NoLink);
        // Tilted 20 deg (the accelerometer sees it) against ARM_MAX_TILT = 10.
        let mut r = Rig::of(frame, &[]);
        let g = 9.80665f32;
        let tilted = ImuReading {
            gyro_frd_rad_s: [0.0; 3],
            accel_frd_m_s2: [0.0, g * 20f32.to_radians().sin(), -g * 20f32.to_radians().cos()],
        };
        for _ in 0..600 {
            r.step(Feed { imu: Some(tilted), ..hb });
        }
        check(&mut r, ArmRefusal::NotLevel);
        // Throttle up.
        let mut r = Rig::of(frame, &[]);
        r.step(Feed { offboard: Some(0.5), ..hb });
        check(&mut r, ArmRefusal::ThrottleHigh);
        // The IMU failing.
        let mut r = Rig::of(frame, &[]);
        r.step(Feed { imu_fails: true, ..hb });
        check(&mut r, ArmRefusal::ImuUnhealthy);
        // Not aligned yet: a fresh core.
        let mut r = Rig::of(frame, &[]);
        r.core = rig::core(frame, &rig::params(frame, &[]));
        r.core.gcs_heartbeat(r.t_us);
        r.step(hb);
        check(&mut r, ArmRefusal::NotAligned);
    }
}

/// The events the core has not handed out yet.
fn events(r: &mut Rig) -> Vec<CoreEvent> {
    core::iter::from_fn(|| r.core.take_event()).collect()
}

/// A failsafe holds only while armed: on the ground it disarms at once and
/// in the air it ends in a disarm, and disarming ends it. So an arm
/// request during one finds the vehicle armed and changes nothing (the
/// descent goes on), and once it has ended, arming is refused, with the
/// reason said, for as long as its cause lasts, then works.
#[test]
fn a_failsafe_is_not_ended_by_arming_and_arming_after_it_waits_for_its_cause_to_clear() {
    for frame in BOTH {
        // In the air, setpoints lost: an arm request does not restart the flight.
        let mut r = Rig::of(frame, &[]);
        r.fly(Feed { heartbeat: true, offboard: Some(0.3), ..Feed::default() });
        let hb = Feed { heartbeat: true, ..Feed::default() };
        r.until(hb, 5.0, |c| c.telemetry().failsafe.is_some()).expect("setpoint loss");
        assert_eq!(r.core.arm(r.t_us), Err(ArmRefusal::AlreadyArmed), "{frame:?}");
        r.step(hb);
        assert_eq!(r.failsafe(), Some(FailsafeReason::OffboardLoss), "{frame:?}: still in failsafe");
        let sp = r.core.telemetry().setpoint;
        assert!((sp.thrust - 0.85 * r.core.thrust_hover()).abs() < 1e-6, "{frame:?}: still descending: {sp:?}");

        // On the ground, armed by command, the ground station lost with no
        // RC: the failsafe disarms at once.
        let mut r = Rig::of(frame, &[]);
        r.step(hb);
        r.core.arm(r.t_us).unwrap();
        r.until(Feed::default(), 6.0, |c| !c.armed()).expect("disarms");
        let said = events(&mut r);
        assert!(said.contains(&CoreEvent::FailsafeEntered(FailsafeReason::GcsLoss)), "{frame:?}: {said:?}");
        assert_eq!(r.failsafe(), None, "{frame:?}: disarming ended it");
        // Still no ground station: refused, and it says why.
        for _ in 0..100 {
            assert_eq!(r.core.arm(r.t_us), Err(ArmRefusal::NoLink), "{frame:?}");
            r.step(Feed::default());
            assert!(!r.core.armed());
            assert_stopped(&r, frame, "refused after a failsafe");
        }
        assert_eq!(events(&mut r)[0], CoreEvent::ArmRefused(ArmRefusal::NoLink), "{frame:?}");
        assert_eq!(ArmRefusal::NoLink.to_string(), "Arming denied: no ground station or RC link");
        // The ground station back: it arms.
        r.step(hb);
        assert_eq!(r.core.arm(r.t_us), Ok(()), "{frame:?}");

        // An IMU fault: once the descent has disarmed it, arming waits
        // for the IMU.
        let mut r = Rig::of(frame, &[]);
        r.fly(Feed { heartbeat: true, offboard: Some(0.3), ..Feed::default() });
        let failing = Feed { imu_fails: true, ..hb };
        r.until(failing, 15.0, |c| !c.armed()).expect("the descent ends in a disarm");
        drop(events(&mut r));
        assert_eq!(r.core.arm(r.t_us), Err(ArmRefusal::ImuUnhealthy), "{frame:?}");
        r.step(failing);
        assert_stopped(&r, frame, "refused with the IMU failing");
        assert_eq!(events(&mut r)[0], CoreEvent::ArmRefused(ArmRefusal::ImuUnhealthy), "{frame:?}");
        r.step(hb);
        assert_eq!(r.core.arm(r.t_us), Ok(()), "{frame:?}: the IMU back, it arms");
    }
}

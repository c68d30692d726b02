//! Failsafe and automatic-disarm timings on the vehicle's clock, sans-io:
//! the flight core stepped every 10 ms with a chosen IMU reading and inputs.
//! For several values of each timeout the action is not taken two samples
//! before the timeout and is taken by the first sample after it; the descent
//! is at the thrust and for the time set; an enable of 0 never triggers; a
//! failsafe clears only as README's "Safety" says (never on a setpoint older
//! than the failsafe); the arm and disarm stick gestures take 1 s of holding.

mod support;

use common::param as p;
use fc::commander::failsafe::FailsafeReason;
use fc::hal::RcFrame;
use support::rig::{BOTH, DT_US, Feed, HOVER, Rig};

/// `at` is not two samples before `from + timeout` and by one sample after it.
fn bracketed(what: &str, from_us: u64, at_us: u64, timeout_s: f32) {
    let timeout_us = (timeout_s as f64 * 1e6).round() as u64;
    let after = at_us - from_us;
    assert!(
        after > timeout_us.saturating_sub(2 * DT_US) && after <= timeout_us + DT_US,
        "{what}: acted {after} us after the cause, timeout {timeout_us} us"
    );
}

const IN_AIR: f32 = 0.3;

#[test]
fn rc_loss_acts_at_fs_rc_timeout() {
    for timeout in [0.2f32, 0.5, 1.35, 4.0] {
        let mut r = Rig::new(&[(p::FS_RC_TIMEOUT, timeout)]);
        let rc = Feed { rc_throttle_us: Some(1500), ..Feed::default() };
        r.fly(rc);
        let lost = r.t_us;
        let at = r.until(Feed::default(), 10.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
        bracketed("FS_RC_TIMEOUT", lost, at, timeout);
        assert_eq!(r.failsafe(), Some(FailsafeReason::RcLoss));
    }
}

#[test]
fn ground_station_loss_acts_at_fs_gcs_timeout_and_never_when_disabled() {
    for timeout in [0.5f32, 2.0, 5.0, 12.5] {
        let mut r = Rig::new(&[(p::FS_GCS_TIMEOUT, timeout)]);
        r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
        let lost = r.t_us;
        let no_heartbeat = Feed { offboard: Some(IN_AIR), ..Feed::default() };
        let at = r.until(no_heartbeat, 20.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
        bracketed("FS_GCS_TIMEOUT", lost, at, timeout);
        assert_eq!(r.failsafe(), Some(FailsafeReason::GcsLoss));
    }
    let mut r = Rig::new(&[(p::FS_GCS_ENABLE, 0.0)]);
    r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    let no_heartbeat = Feed { offboard: Some(IN_AIR), ..Feed::default() };
    assert_eq!(r.until(no_heartbeat, 60.0, |c| c.telemetry().failsafe.is_some()), None, "FS_GCS_ENABLE = 0");
    assert!(r.core.armed());
}

#[test]
fn setpoint_loss_acts_at_com_of_loss_t_while_heartbeats_continue() {
    for timeout in [0.1f32, 1.0, 3.3] {
        for manual in [false, true] {
            let mut r = Rig::new(&[(p::COM_OF_LOSS_T, timeout)]);
            let feed = match manual {
                false => Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() },
                true => Feed { heartbeat: true, manual: Some((IN_AIR * 1000.0) as i16), ..Feed::default() },
            };
            r.fly(feed);
            let lost = r.t_us;
            let heartbeats = Feed { heartbeat: true, ..Feed::default() };
            let at = r.until(heartbeats, 10.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
            bracketed(if manual { "COM_OF_LOSS_T manual" } else { "COM_OF_LOSS_T offboard" }, lost, at, timeout);
            assert_eq!(r.failsafe(), Some(FailsafeReason::OffboardLoss));
        }
    }
}

#[test]
fn the_descent_is_at_fs_desc_thr_for_fs_desc_time_then_it_disarms() {
    for (fraction, time) in [(0.85f32, 10.0f32), (0.5, 3.0), (0.95, 0.5)] {
        let mut r = Rig::new(&[(p::FS_DESC_THR, fraction), (p::FS_DESC_TIME, time)]);
        r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
        let hb = Feed { heartbeat: true, ..Feed::default() };
        let entered = r.until(hb, 5.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
        let sp = r.core.telemetry().setpoint;
        assert!((sp.thrust - fraction * HOVER).abs() < 1e-6, "descent thrust {} for {fraction}", sp.thrust);
        assert_eq!((sp.euler_rad[0], sp.euler_rad[1]), (0.0, 0.0), "levelled");
        let disarmed = r.until(hb, 200.0, |c| !c.armed()).expect("disarms");
        bracketed("FS_DESC_TIME", entered, disarmed, time);
        let pulses = r.core.telemetry().outputs.esc_pulse_us;
        assert!(pulses.iter().all(|&p| p <= 1000), "motors off: {pulses:?}");
    }
}

#[test]
fn the_imu_fault_failsafe_acts_on_the_tenth_failed_read() {
    let mut r = Rig::new(&[]);
    let feed = Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() };
    r.fly(feed);
    let failing = Feed { imu_fails: true, ..feed };
    for _ in 0..9 {
        r.step(failing);
        assert_eq!(r.failsafe(), None, "nine failed reads are not a fault yet");
    }
    r.step(failing);
    assert_eq!(r.failsafe(), Some(FailsafeReason::ImuFault));
    // With no attitude the "+" quad flies on open loop: the four ESCs equal
    // (no differential thrust to tip it) at the descent thrust, not stopped;
    // disarmed when the descent time is over.
    let entered = r.t_us;
    r.step(failing);
    let t = r.core.telemetry();
    assert!(!t.imu_healthy && t.armed && t.control == [0.0; 3], "{t:?}");
    let pulses = t.outputs.esc_pulse_us;
    assert!(pulses.iter().all(|&p| p == pulses[0] && p > 1100), "level open-loop descent: {pulses:?}");
    assert!((t.setpoint.thrust - 0.85 * HOVER).abs() < 1e-6);
    let disarmed = r.until(failing, 15.0, |c| !c.armed()).expect("disarms");
    bracketed("FS_DESC_TIME on an IMU fault", entered, disarmed, 10.0);
}

#[test]
fn on_the_ground_never_taken_off_it_disarms_at_com_disarm_prflt() {
    for timeout in [1.0f32, 4.5, 10.0] {
        let mut r = Rig::new(&[(p::COM_DISARM_PRFLT, timeout)]);
        let hb = Feed { heartbeat: true, ..Feed::default() };
        r.step(hb);
        r.core.arm(r.t_us).unwrap();
        let armed = r.t_us;
        let at = r.until(hb, 20.0, |c| !c.armed()).expect("disarms");
        bracketed("COM_DISARM_PRFLT", armed, at, timeout);
    }
}

#[test]
fn after_a_flight_at_rest_on_the_ground_it_disarms_at_com_disarm_land() {
    for timeout in [0.1f32, 2.0, 7.5] {
        let mut r = Rig::new(&[(p::COM_DISARM_LAND, timeout)]);
        r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
        let down = Feed { heartbeat: true, offboard: Some(0.0), ..Feed::default() };
        r.step(down);
        let landed = r.t_us;
        let at = r.until(down, 20.0, |c| !c.armed()).expect("disarms");
        bracketed("COM_DISARM_LAND", landed - DT_US, at, timeout);
    }
}

#[test]
fn a_failsafe_clears_only_on_a_fresh_setpoint_from_a_working_link() {
    // Setpoint loss: heartbeats alone do not clear it; a new setpoint does.
    let mut r = Rig::new(&[]);
    r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    let hb = Feed { heartbeat: true, ..Feed::default() };
    r.until(hb, 5.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
    for _ in 0..50 {
        r.step(hb);
    }
    assert_eq!(r.failsafe(), Some(FailsafeReason::OffboardLoss), "heartbeats alone do not clear it");
    r.step(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    assert_eq!(r.failsafe(), None, "a fresh setpoint clears it");
    assert!(r.core.armed());

    // Ground-station loss: setpoints without heartbeats do not clear it.
    let mut r = Rig::new(&[]);
    r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    let setpoints = Feed { offboard: Some(IN_AIR), ..Feed::default() };
    r.until(setpoints, 10.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
    for _ in 0..50 {
        r.step(setpoints);
    }
    assert_eq!(r.failsafe(), Some(FailsafeReason::GcsLoss), "setpoints alone do not clear it");
    r.step(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    assert_eq!(r.failsafe(), None, "heartbeats back and a fresh setpoint clear it");

    // RC loss: a fresh RC frame clears it.
    let mut r = Rig::new(&[]);
    let rc = Feed { rc_throttle_us: Some(1500), ..Feed::default() };
    r.fly(rc);
    r.until(Feed::default(), 5.0, |c| c.telemetry().failsafe.is_some()).expect("failsafe");
    r.step(rc);
    assert_eq!(r.failsafe(), None, "a fresh RC frame clears it");
}

#[test]
fn the_imu_fault_failsafe_clears_only_with_the_imu_back_and_a_fresh_setpoint() {
    let feed = Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() };
    let hb = Feed { heartbeat: true, ..Feed::default() };

    // Setpoints go on through the fault: while the IMU fails they do not
    // clear it; the first sample with the IMU back does, and the vehicle
    // flies the setpoint again instead of the descent.
    let mut r = Rig::new(&[]);
    r.fly(feed);
    let failing = Feed { imu_fails: true, ..feed };
    r.until(failing, 1.0, |c| c.telemetry().failsafe.is_some()).expect("IMU fault");
    for _ in 0..50 {
        r.step(failing);
        assert_eq!(r.failsafe(), Some(FailsafeReason::ImuFault), "fresh setpoints, the IMU still failing");
    }
    r.step(feed);
    assert_eq!(r.failsafe(), None, "the IMU back and a setpoint newer than the failsafe");
    assert!(r.core.armed() && r.core.telemetry().setpoint.thrust == IN_AIR);

    // Setpoints stopped as the IMU failed: the IMU back within COM_OF_LOSS_T
    // of the last one (so no setpoint loss either) does not clear it, the
    // last setpoint being older than the failsafe; a fresh one does.
    let mut r = Rig::new(&[]);
    r.fly(feed);
    let last_setpoint = r.t_us;
    r.until(Feed { imu_fails: true, ..hb }, 1.0, |c| c.telemetry().failsafe.is_some()).expect("IMU fault");
    for _ in 0..20 {
        r.step(hb);
        assert_eq!(r.failsafe(), Some(FailsafeReason::ImuFault), "the IMU back, no setpoint since the fault");
        assert!((r.core.telemetry().setpoint.thrust - 0.85 * HOVER).abs() < 1e-6, "still descending");
    }
    assert!(r.t_us - last_setpoint < 1_000_000, "within COM_OF_LOSS_T of the last setpoint");
    r.step(feed);
    assert_eq!(r.failsafe(), None, "a fresh setpoint clears it");
    assert!(r.core.armed());
}

#[test]
fn a_setpoint_older_than_the_ground_station_loss_does_not_clear_it() {
    // Heartbeats stop; setpoints go on until 50 ms before the failsafe.
    let mut r = Rig::new(&[(p::FS_GCS_TIMEOUT, 1.0)]);
    r.fly(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    for _ in 0..95 {
        r.step(Feed { offboard: Some(IN_AIR), ..Feed::default() });
    }
    assert_eq!(r.failsafe(), None);
    r.until(Feed::default(), 1.0, |c| c.telemetry().failsafe.is_some()).expect("ground station loss");
    assert_eq!(r.failsafe(), Some(FailsafeReason::GcsLoss));
    // Heartbeats back, the last setpoint still within COM_OF_LOSS_T but
    // older than the failsafe: not cleared.
    let hb = Feed { heartbeat: true, ..Feed::default() };
    for _ in 0..20 {
        r.step(hb);
        assert_eq!(r.failsafe(), Some(FailsafeReason::GcsLoss), "heartbeats and an old setpoint");
    }
    r.step(Feed { heartbeat: true, offboard: Some(IN_AIR), ..Feed::default() });
    assert_eq!(r.failsafe(), None, "heartbeats and a fresh setpoint clear it");
}

#[test]
fn the_stick_gestures_arm_and_disarm_after_1_s_held() {
    let yaw = |us: u16| RcFrame { pulses_us: [1500, 1500, 1000, us, 1500, 1500] };
    for frame in BOTH {
        let mut r = Rig::of(frame, &[]);
        // The sticks centred first: the link is up and nothing is held.
        for _ in 0..10 {
            r.step(Feed { rc: Some(yaw(1500)), ..Feed::default() });
        }
        // Throttle low, yaw right from the next sample on.
        let held = r.t_us + DT_US;
        let armed = r.until(Feed { rc: Some(yaw(2000)), ..Feed::default() }, 3.0, |c| c.armed()).expect("arms");
        bracketed(&format!("{frame:?} arm gesture"), held, armed, 1.0);
        for _ in 0..10 {
            r.step(Feed { rc: Some(yaw(1500)), ..Feed::default() });
        }
        let held = r.t_us + DT_US;
        let off = r.until(Feed { rc: Some(yaw(1000)), ..Feed::default() }, 3.0, |c| !c.armed()).expect("disarms");
        bracketed(&format!("{frame:?} disarm gesture"), held, off, 1.0);
        let pulses = r.core.telemetry().outputs.esc_pulse_us;
        assert!(pulses.iter().all(|&p| p <= 1000), "{frame:?}: motors stopped {pulses:?}");
    }
}

//! The station's attitude setpoint, streamed. MAVLink setpoints are a
//! stream: the vehicle takes the lack of one for COM_OF_LOSS_T as a lost
//! link and fails safe. So the latest setpoint the API or a record gave is
//! sent again at [`RATE_HZ`] until it is replaced or released, and released
//! when the vehicle is seen to disarm (a new flight starts from none). If
//! the daemon or its link dies, the stream stops and the vehicle's failsafe
//! acts, as it should.
//!
//! Setpoints are typed here, in SI: [`AttitudeSetpoint`] is what the station
//! sends, [`AttitudeTarget`] what the vehicle reports it flies (the one
//! place a MAVLink quaternion becomes Euler angles on the station).

use super::Hub;
use common::frame::{Euler, Quat};
use mavlink::dialects::common as m;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// An attitude and collective thrust for the vehicle to hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeSetpoint {
    /// Roll, pitch, yaw [rad] (FRD body against NED).
    pub euler_rad: [f64; 3],
    /// Normalised collective thrust 0..1.
    pub thrust: f64,
}

impl AttitudeSetpoint {
    /// Level, at `thrust`.
    pub fn level(thrust: f64) -> Self {
        Self { euler_rad: [0.0; 3], thrust }
    }

    /// SET_ATTITUDE_TARGET to `(sys, comp)`: attitude and thrust, body rates ignored.
    pub fn message(&self, sys: u8, comp: u8) -> m::MavMessage {
        let [roll, pitch, yaw] = self.euler_rad.map(|v| v as f32);
        let q = Quat::from_euler(Euler { roll_rad: roll, pitch_rad: pitch, yaw_rad: yaw });
        m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: 0,
            q: q.to_array(),
            body_roll_rate: 0.0,
            body_pitch_rate: 0.0,
            body_yaw_rate: 0.0,
            thrust: self.thrust as f32,
            target_system: sys,
            target_component: comp,
            type_mask: m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            ..Default::default()
        })
    }
}

/// What the vehicle's ATTITUDE_TARGET says it flies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeTarget {
    pub euler_rad: [f64; 3],
    pub rate_frd_rad_s: [f64; 3],
    pub thrust: f64,
}

impl AttitudeTarget {
    pub fn of(t: &m::ATTITUDE_TARGET_DATA) -> Self {
        let e = Quat::from_array(t.q).to_euler();
        Self {
            euler_rad: [e.roll_rad, e.pitch_rad, e.yaw_rad].map(|v| v as f64),
            rate_frd_rad_s: [t.body_roll_rate, t.body_pitch_rate, t.body_yaw_rate].map(|v| v as f64),
            thrust: t.thrust as f64,
        }
    }
}

/// How often the held setpoint is sent (PX4 wants offboard setpoints at
/// 2 Hz at least; QGroundControl sends its virtual joystick at 25 Hz).
pub const RATE_HZ: u64 = 20;

/// The setpoint held, shared by the API, records and the streaming task.
#[derive(Clone, Debug, Default)]
pub struct Held(Arc<Mutex<Option<m::MavMessage>>>);

impl Held {
    pub fn set(&self, msg: m::MavMessage) {
        *self.0.lock().expect("held setpoint") = Some(msg);
    }

    pub fn release(&self) {
        *self.0.lock().expect("held setpoint") = None;
    }

    pub fn get(&self) -> Option<m::MavMessage> {
        self.0.lock().expect("held setpoint").clone()
    }
}

/// Stream `hub`'s held setpoint until the hub's router is gone.
pub fn spawn(hub: Hub) {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(1000 / RATE_HZ));
        let mut was_armed = false;
        loop {
            tick.tick().await;
            let armed = hub.store.armed().await;
            if was_armed && !armed {
                hub.held.release();
            }
            was_armed = armed;
            if let Some(msg) = hub.held.get()
                && !hub.send_checked(msg).await
            {
                return;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setpoint_sent_comes_back_as_the_same_angles_from_the_vehicles_report() {
        let sp = AttitudeSetpoint { euler_rad: [0.2, -0.1, 1.0], thrust: 0.3 };
        let m::MavMessage::SET_ATTITUDE_TARGET(s) = sp.message(1, 1) else { panic!() };
        // Nose up is negative pitch's opposite: +0.2 rad roll is right wing down.
        let t = AttitudeTarget::of(&m::ATTITUDE_TARGET_DATA { q: s.q, thrust: s.thrust, ..Default::default() });
        for i in 0..3 {
            assert!((t.euler_rad[i] - sp.euler_rad[i]).abs() < 1e-6, "{t:?}");
        }
        assert!((t.thrust - 0.3).abs() < 1e-7);
        assert_eq!(s.type_mask.bits(), 0x07, "body rates ignored");
    }
}

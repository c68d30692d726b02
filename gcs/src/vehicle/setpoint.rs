//! The station's attitude setpoint, streamed. MAVLink setpoints are a
//! stream: the vehicle takes the lack of one for COM_OF_LOSS_T as a lost
//! link and fails safe. So the latest setpoint the API or a record gave is
//! sent again at [`RATE_HZ`] until it is replaced or released, and released
//! when the vehicle is seen to disarm (a new flight starts from none). If
//! the daemon or its link dies, the stream stops and the vehicle's failsafe
//! acts, as it should.

use super::Hub;
use mavlink::dialects::common as m;
use std::sync::{Arc, Mutex};
use std::time::Duration;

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
            let armed = hub.state.lock().expect("vehicle state").armed();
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

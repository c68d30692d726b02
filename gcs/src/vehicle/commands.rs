//! Commands to the vehicle (COMMAND_LONG), answered by its COMMAND_ACK.

use super::Hub;
use mavlink::dialects::common as m;
use std::time::Duration;

/// Why a command got no result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandError {
    NoVehicle,
    /// No COMMAND_ACK after every retry.
    Timeout,
}

/// Send a command and wait for its acknowledgement (3 tries, 1 s each,
/// with the `confirmation` counter raised on each retry as the protocol asks).
/// A refusal comes with the vehicle's STATUSTEXT, which follows its ACK.
pub async fn command(
    hub: &Hub,
    command: m::MavCmd,
    params: [f32; 7],
) -> Result<(m::MavResult, Option<String>), CommandError> {
    let (sys, comp) = hub.vehicle_id().await.ok_or(CommandError::NoVehicle)?;
    let mut rx = hub.subscribe();
    for confirmation in 0..3u8 {
        hub.send(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: sys,
            target_component: comp,
            confirmation,
        }))
        .await;
        let me = hub.system_id();
        let ack = Hub::wait_for(&mut rx, Duration::from_secs(1), |f| match f.message() {
            // Only the answer to us: an ACK addressed to another client is not ours.
            Some(m::MavMessage::COMMAND_ACK(a))
                if f.from_vehicle_link()
                    && f.system_id == sys
                    && a.command == command
                    && (a.target_system == 0 || a.target_system == me) =>
            {
                Some(a.result)
            }
            _ => None,
        })
        .await;
        if let Some(r) = ack {
            if r == m::MavResult::MAV_RESULT_ACCEPTED {
                return Ok((r, None));
            }
            let why = Hub::wait_for(&mut rx, Duration::from_millis(300), |f| match f.message() {
                Some(m::MavMessage::STATUSTEXT(t)) if f.from_vehicle_link() && f.system_id == sys => {
                    t.text.to_str().ok().map(str::to_string)
                }
                _ => None,
            })
            .await;
            return Ok((r, why));
        }
    }
    Err(CommandError::Timeout)
}

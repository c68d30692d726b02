//! The command service: COMMAND_LONG and COMMAND_INT, each answered with a
//! COMMAND_ACK whose result says what happened (a refusal's reason follows
//! as STATUSTEXT from the commander's events).

use super::dialect::{self, cmd};
use super::outbound::{Outbound, result, severity};
use super::outbox::Outbox;
use super::telemetry::{DEFAULT_INTERVALS_US, Streams};
use crate::commander::arming::ArmRefusal;
use crate::core::{DisarmRefusal, FlightCore};
use common::param::{PARAMS, ParamId};

/// Who sent a command, and so who its answer is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sender {
    pub system: u8,
    pub component: u8,
}

/// What the command changed beyond its answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Effect {
    /// The commander queued events (a refusal's reason) to send now.
    pub events: bool,
}

fn ack(out: &mut Outbox, command: u16, res: u8, from: Sender) {
    out.push(Outbound::CommandAck {
        command,
        result: res,
        target_system: from.system,
        target_component: from.component,
    });
}

/// Act on `command` with parameters `p` at `now_us`.
pub fn handle(
    core: &mut FlightCore,
    streams: &mut Streams,
    now_us: u64,
    command: u16,
    p: [f32; 7],
    from: Sender,
    out: &mut Outbox,
) -> Effect {
    match command {
        cmd::COMPONENT_ARM_DISARM => return arm_disarm(core, now_us, p, from, out),
        cmd::DO_MOTOR_TEST => match core.motor_test(now_us, p) {
            Ok(()) => ack(out, command, result::ACCEPTED, from),
            Err(r) => {
                ack(out, command, result::DENIED, from);
                out.push(Outbound::status_text(severity::WARNING, r.text()));
            }
        },
        cmd::SET_MESSAGE_INTERVAL => {
            let res = match streams.set_interval(p[0] as u32, p[1]) {
                Ok(()) => result::ACCEPTED,
                Err(_) => result::DENIED,
            };
            ack(out, command, res, from);
        }
        cmd::GET_MESSAGE_INTERVAL => {
            ack(out, command, result::ACCEPTED, from);
            let interval_us = streams.interval_us(p[0] as u32);
            out.push(Outbound::MessageInterval { message_id: p[0] as u16, interval_us });
        }
        cmd::REQUEST_MESSAGE | cmd::REQUEST_AUTOPILOT_CAPABILITIES | cmd::REQUEST_PROTOCOL_VERSION => {
            let id = match command {
                cmd::REQUEST_AUTOPILOT_CAPABILITIES => dialect::AUTOPILOT_VERSION,
                cmd::REQUEST_PROTOCOL_VERSION => dialect::PROTOCOL_VERSION,
                _ => p[0] as u32,
            };
            match requested(id, p[1]) {
                Some(m) => {
                    ack(out, command, result::ACCEPTED, from);
                    out.push(m);
                }
                None => ack(out, command, result::DENIED, from),
            }
        }
        _ => ack(out, command, result::UNSUPPORTED, from),
    }
    Effect::default()
}

/// The message MAV_CMD_REQUEST_MESSAGE asks for (`param2` is a
/// PARAM_VALUE's index), if the vehicle sends it.
fn requested(id: u32, param2: f32) -> Option<Outbound> {
    match id {
        dialect::AUTOPILOT_VERSION => Some(Outbound::AutopilotVersion),
        dialect::PROTOCOL_VERSION => Some(Outbound::ProtocolVersion),
        dialect::COMPONENT_METADATA => Some(Outbound::ComponentMetadata),
        dialect::COMPONENT_INFORMATION => Some(Outbound::ComponentInformation),
        dialect::PARAM_VALUE if param2 >= 0.0 && (param2 as usize) < PARAMS.len() => {
            Some(Outbound::ParamValue(ParamId(param2 as usize)))
        }
        _ => DEFAULT_INTERVALS_US.iter().find(|s| s.0 == id).map(|s| s.1),
    }
}

/// MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arms, 0 disarms (param2
/// [`cmd::FORCE_MAGIC`] forces it in flight); anything else is denied.
fn arm_disarm(core: &mut FlightCore, now_us: u64, p: [f32; 7], from: Sender, out: &mut Outbox) -> Effect {
    let command = cmd::COMPONENT_ARM_DISARM;
    if p[0] == 1.0 {
        match core.arm(now_us) {
            // Already armed is what was asked for (a retry whose first ACK
            // was lost must not read as a refusal).
            Ok(()) | Err(ArmRefusal::AlreadyArmed) => ack(out, command, result::ACCEPTED, from),
            Err(r) => {
                let res = if r.is_temporary() { result::TEMPORARILY_REJECTED } else { result::DENIED };
                ack(out, command, res, from);
                return Effect { events: true };
            }
        }
    } else if p[0] == 0.0 {
        match core.disarm(p[1] == cmd::FORCE_MAGIC) {
            Ok(()) => ack(out, command, result::ACCEPTED, from),
            Err(DisarmRefusal::ThrustNotLow) => {
                ack(out, command, result::DENIED, from);
                // FORCE_MAGIC's value, spelled out: no float formatting on the firmware.
                out.push(Outbound::status_text(severity::WARNING, "Disarm denied: thrust not low (21196 forces)"));
            }
        }
    } else {
        ack(out, command, result::DENIED, from);
    }
    Effect::default()
}

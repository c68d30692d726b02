//! The JSON shapes of the station's typed values that more than one route
//! shows: a setpoint the vehicle flies, a decoded message, a frame as the
//! message stream sends it. Degrees here, radians everywhere behind.

use crate::frame::Frame;
use crate::vehicle::setpoint::AttitudeTarget;
use mavlink::dialects::common as m;
use serde_json::{Value, json};

/// ATTITUDE_TARGET as angles in degrees (the dashboard does no quaternion arithmetic).
pub fn attitude_target(t: &AttitudeTarget) -> Value {
    let [r, p, y] = t.euler_rad.map(f64::to_degrees);
    let [pr, qr, rr] = t.rate_frd_rad_s.map(f64::to_degrees);
    json!({"roll_deg": r, "pitch_deg": p, "yaw_deg": y, "thrust": t.thrust,
        "roll_rate_deg_s": pr, "pitch_rate_deg_s": qr, "yaw_rate_deg_s": rr})
}

/// The decoded message as JSON (`None` outside the dialect). A message the
/// JSON form cannot hold (a text field that is not UTF-8) comes as
/// `{"error", "payload_hex"}`: said, and nothing of it lost.
pub fn message(f: &Frame) -> Option<Value> {
    let msg = f.message()?;
    Some(serde_json::to_value(msg).unwrap_or_else(|e| {
        let hex: String = f.payload().iter().map(|b| format!("{b:02x}")).collect();
        json!({ "error": format!("{} not shown as JSON: {e}", f.name()), "payload_hex": hex })
    }))
}

/// The frame as the API's message stream sends it, serialised once however
/// many streams send it: straight to text, no JSON tree built (the tree only
/// for a message the text cannot hold).
pub fn stream_text(f: &Frame) -> &str {
    f.shared_text(|f| text_of(f, f.message()).or_else(|_| text_of(f, message(f))).unwrap_or_default())
}

fn text_of<M: serde::Serialize>(f: &Frame, message: M) -> serde_json::Result<String> {
    #[derive(serde::Serialize)]
    struct Stream<M> {
        time: f64,
        system_id: u8,
        component_id: u8,
        sequence: u8,
        name: &'static str,
        id: u32,
        message: M,
        /// ATTITUDE_TARGET's attitude in degrees: the dashboard's angles
        /// come from here, not from its own quaternion arithmetic.
        #[serde(skip_serializing_if = "Option::is_none")]
        attitude_target: Option<Value>,
    }
    serde_json::to_string(&Stream {
        time: crate::clock::unix_s(f.received),
        system_id: f.system_id,
        component_id: f.component_id,
        sequence: f.sequence,
        name: f.name(),
        id: f.message_id,
        message,
        attitude_target: match f.message() {
            Some(m::MavMessage::ATTITUDE_TARGET(t)) => Some(attitude_target(&AttitudeTarget::of(t))),
            _ => None,
        },
    })
}

//! A MAVLink frame as the ground station handles it: the raw bytes (routed
//! and logged untouched), the header, and the decoded message if the dialect
//! knows it.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::time::SystemTime;

/// A received or generated frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub raw: Vec<u8>,
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub system_id: u8,
    pub component_id: u8,
    pub message_id: u32,
    pub message: Option<MavMessage>,
    /// Wall-clock arrival time.
    pub received: SystemTime,
    /// The endpoint it came in on ([`crate::router::INTERNAL`] for the
    /// station's own): only the vehicle link speaks for the vehicle.
    pub source: crate::router::EndpointId,
    /// The stream's JSON form, made by the first subscriber that needs it
    /// and shared by the others.
    json: std::sync::OnceLock<Box<str>>,
}

impl Frame {
    pub fn from_checked(f: &fc::link::framer::Frame<'_>) -> Self {
        Self {
            raw: f.raw.to_vec(),
            version: f.version,
            sequence: f.sequence,
            system_id: f.system_id,
            component_id: f.component_id,
            message_id: f.message_id,
            message: MavMessage::parse(f.version, f.message_id, f.payload).ok(),
            received: SystemTime::now(),
            source: crate::router::INTERNAL,
            json: std::sync::OnceLock::new(),
        }
    }

    /// Whether it came in on the vehicle link.
    pub fn from_vehicle_link(&self) -> bool {
        self.source == crate::router::VEHICLE_LINK
    }

    /// Encode one of our own messages.
    pub fn encode(system_id: u8, component_id: u8, sequence: u8, msg: MavMessage) -> Self {
        let mut raw = Vec::with_capacity(64);
        let header = MavHeader { system_id: system_id as _, component_id, sequence };
        mavlink::write_v2_msg(&mut raw, header, &msg).expect("writing to a Vec cannot fail");
        Self {
            raw,
            version: MavlinkVersion::V2,
            sequence,
            system_id,
            component_id,
            message_id: msg.message_id(),
            message: Some(msg),
            received: SystemTime::now(),
            source: crate::router::INTERNAL,
            json: std::sync::OnceLock::new(),
        }
    }

    /// `(system, component)` this frame is addressed to; `None` or 0 means everyone.
    pub fn target(&self) -> (u8, u8) {
        match &self.message {
            Some(m) => (m.target_system_id().unwrap_or(0), m.target_component_id().unwrap_or(0)),
            None => (0, 0),
        }
    }

    /// The decoded message as JSON (`None` outside the dialect). A message
    /// the JSON form cannot hold (a text field that is not UTF-8) comes as
    /// `{"error", "payload_hex"}`: said, and nothing of it lost.
    pub fn message_json(&self) -> Option<serde_json::Value> {
        let m = self.message.as_ref()?;
        Some(serde_json::to_value(m).unwrap_or_else(|e| {
            let header = if self.version == MavlinkVersion::V2 { 10 } else { 6 };
            let payload = self.raw.get(header..header + self.raw.get(1).copied().unwrap_or(0) as usize).unwrap_or(&[]);
            let hex: String = payload.iter().map(|b| format!("{b:02x}")).collect();
            serde_json::json!({ "error": format!("{} not shown as JSON: {e}", self.name()), "payload_hex": hex })
        }))
    }

    /// The frame as the API's message stream sends it, serialised once
    /// however many streams send it.
    pub fn json(&self) -> &str {
        self.json.get_or_init(|| {
            let time = self.received.duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0);
            serde_json::json!({
                "time": time,
                "system_id": self.system_id, "component_id": self.component_id, "sequence": self.sequence,
                "name": self.name(), "id": self.message_id,
                "message": self.message_json(),
            })
            .to_string()
            .into()
        })
    }

    pub fn name(&self) -> &'static str {
        match &self.message {
            Some(m) => m.message_name(),
            None => "UNKNOWN",
        }
    }
}

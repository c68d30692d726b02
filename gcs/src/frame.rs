//! A MAVLink frame as the ground station handles it: the raw bytes (routed
//! and logged untouched), the header, and the message, decoded the first
//! time a consumer asks for it (most routed frames never are: the router
//! reads a target only from messages that have one).

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::sync::OnceLock;
use std::time::SystemTime;

/// The dialect's messages by id: (id, name, whether it has a target),
/// sorted by id for a binary search (no hashing on the hot path).
fn dialect() -> &'static [(u32, &'static str, bool)] {
    static TABLE: OnceLock<Vec<(u32, &'static str, bool)>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t: Vec<_> = MavMessage::all_messages()
            .iter()
            .map(|&(name, id)| {
                let targeted = MavMessage::default_message_from_id(id).is_some_and(|m| m.target_system_id().is_some());
                (id, name, targeted)
            })
            .collect();
        t.sort_unstable_by_key(|e| e.0);
        t
    })
}

fn lookup(id: u32) -> Option<&'static (u32, &'static str, bool)> {
    let t = dialect();
    t.binary_search_by_key(&id, |e| e.0).ok().map(|i| &t[i])
}

/// A received or generated frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub raw: Vec<u8>,
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub system_id: u8,
    pub component_id: u8,
    pub message_id: u32,
    /// Decoded on first use; `None` outside the dialect or malformed.
    message: OnceLock<Option<MavMessage>>,
    /// Wall-clock arrival time.
    pub received: SystemTime,
    /// The endpoint it came in on ([`crate::router::INTERNAL`] for the
    /// station's own): only the vehicle link speaks for the vehicle.
    pub source: crate::router::EndpointId,
    /// The API stream's text of it, made by the first subscriber that needs
    /// it and shared by the others.
    text: OnceLock<Box<str>>,
}

/// The name of a message id without decoding ("UNKNOWN" outside the dialect).
pub fn name_of(message_id: u32) -> &'static str {
    lookup(message_id).map_or("UNKNOWN", |d| d.1)
}

/// The message of a frame that has target fields, decoded (`None` for a
/// message without them, outside the dialect, or malformed): what routing
/// needs, and the consumers get it without decoding again.
pub fn targeted_message(version: MavlinkVersion, message_id: u32, payload: &[u8]) -> Option<MavMessage> {
    if !lookup(message_id).is_some_and(|d| d.2) {
        return None;
    }
    MavMessage::parse(version, message_id, payload).ok()
}

/// `(system, component)` a message is addressed to; 0 means everyone.
pub fn target_of(m: Option<&MavMessage>) -> (u8, u8) {
    m.map_or((0, 0), |m| (m.target_system_id().unwrap_or(0), m.target_component_id().unwrap_or(0)))
}

/// A checked frame's header, kept beside its bytes where no [`Frame`] is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub system_id: u8,
    pub component_id: u8,
    pub message_id: u32,
}

impl From<&fc::link::framer::Frame<'_>> for Header {
    fn from(f: &fc::link::framer::Frame<'_>) -> Self {
        Self {
            version: f.version,
            sequence: f.sequence,
            system_id: f.system_id,
            component_id: f.component_id,
            message_id: f.message_id,
        }
    }
}

impl Frame {
    pub fn from_checked(f: &fc::link::framer::Frame<'_>) -> Self {
        Self::from_parts(f.raw.to_vec(), f.into(), crate::router::INTERNAL, SystemTime::now())
    }

    /// A frame of `raw` bytes with header `h`, from `source`.
    pub fn from_parts(raw: Vec<u8>, h: Header, source: crate::router::EndpointId, received: SystemTime) -> Self {
        Self::with_message(raw, h, source, received, None)
    }

    /// [`Self::from_parts`] with its message already decoded.
    pub fn with_message(
        raw: Vec<u8>,
        h: Header,
        source: crate::router::EndpointId,
        received: SystemTime,
        message: Option<MavMessage>,
    ) -> Self {
        Self {
            raw,
            version: h.version,
            sequence: h.sequence,
            system_id: h.system_id,
            component_id: h.component_id,
            message_id: h.message_id,
            message: match message {
                Some(m) => OnceLock::from(Some(m)),
                None => OnceLock::new(),
            },
            received,
            source,
            text: OnceLock::new(),
        }
    }

    pub fn header(&self) -> Header {
        Header {
            version: self.version,
            sequence: self.sequence,
            system_id: self.system_id,
            component_id: self.component_id,
            message_id: self.message_id,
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
            message: OnceLock::from(Some(msg)),
            received: SystemTime::now(),
            source: crate::router::INTERNAL,
            text: OnceLock::new(),
        }
    }

    /// The payload as received (MAVLink 2 may have trimmed its zeros).
    pub fn payload(&self) -> &[u8] {
        let header = if self.version == MavlinkVersion::V2 { 10 } else { 6 };
        let len = self.raw.get(1).copied().unwrap_or(0) as usize;
        self.raw.get(header..header + len).unwrap_or(&[])
    }

    /// The message, decoded once on the first call.
    pub fn message(&self) -> Option<&MavMessage> {
        self.message.get_or_init(|| MavMessage::parse(self.version, self.message_id, self.payload()).ok()).as_ref()
    }

    /// Whether the message has been decoded yet.
    pub fn is_decoded(&self) -> bool {
        self.message.get().is_some()
    }

    /// `(system, component)` this frame is addressed to; 0 means everyone.
    /// Only a message with target fields is decoded for it.
    pub fn target(&self) -> (u8, u8) {
        if !lookup(self.message_id).is_some_and(|d| d.2) {
            return (0, 0);
        }
        target_of(self.message())
    }

    /// The text an API stream makes of this frame ([`crate::api::shapes::stream_text`]),
    /// made once by the first stream that needs it and shared by the others.
    pub fn shared_text(&self, make: impl FnOnce(&Frame) -> String) -> &str {
        self.text.get_or_init(|| make(self).into())
    }

    /// The message's name from its id, without decoding ("UNKNOWN" outside the dialect).
    pub fn name(&self) -> &'static str {
        name_of(self.message_id)
    }
}

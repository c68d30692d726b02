//! What the station knows of the vehicle from its messages: identity and
//! heartbeat, the other systems heard, the parameter cache and the status
//! texts. The store's task owns it ([`super::store::Store`]); everything
//! else asks the store.

use crate::clock::Clock;
use crate::frame::Frame;
use mavlink::MessageData;
use mavlink::dialects::common as m;
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, SystemTime};
use tokio::time::Instant;

/// A parameter as the vehicle last reported it.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamEntry {
    pub value: f32,
    pub param_type: m::MavParamType,
    pub index: u16,
    pub updated: SystemTime,
}

/// The vehicle's last heartbeat.
#[derive(Clone, Debug)]
pub struct Heartbeat {
    pub system_id: u8,
    pub component_id: u8,
    pub data: m::HEARTBEAT_DATA,
    pub at: Instant,
}

/// Another system seen: listed, never taken for the vehicle.
#[derive(Clone, Debug)]
pub struct OtherSystem {
    pub component_id: u8,
    pub mavtype: m::MavType,
    pub autopilot: m::MavAutopilot,
    /// The endpoint its heartbeat came in on.
    pub endpoint: crate::router::EndpointId,
    pub at: Instant,
}

/// Other systems listed at most (the longest silent gives way).
pub const OTHERS_MAX: usize = 32;
/// The vehicle is another system only after its own has been silent this long.
pub const VEHICLE_SILENCE: Duration = Duration::from_secs(5);

/// State kept from the vehicle's messages.
#[derive(Clone, Debug, Default)]
pub struct VehicleState {
    pub heartbeat: Option<Heartbeat>,
    /// Systems other than the vehicle, by system id.
    pub others: BTreeMap<u8, OtherSystem>,
    pub params: BTreeMap<String, ParamEntry>,
    pub param_count: Option<u16>,
    pub status_texts: VecDeque<(SystemTime, u8, String)>,
    /// Its AUTOPILOT_VERSION (capabilities, firmware version), once asked.
    pub version: Option<m::AUTOPILOT_VERSION_DATA>,
}

impl VehicleState {
    pub fn armed(&self) -> bool {
        self.heartbeat.as_ref().is_some_and(|h| h.data.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    }

    pub fn param(&self, name: &str) -> Option<&ParamEntry> {
        self.params.get(name)
    }

    /// Take what `f` tells of the vehicle, at `clock`'s time.
    pub fn update(&mut self, f: &Frame, clock: &Clock) {
        // Only these are decoded: every other frame passes untouched.
        const KEPT: [u32; 4] =
            [m::HEARTBEAT_DATA::ID, m::PARAM_VALUE_DATA::ID, m::STATUSTEXT_DATA::ID, m::AUTOPILOT_VERSION_DATA::ID];
        if !KEPT.contains(&f.message_id) {
            return;
        }
        let Some(msg) = f.message() else { return };
        match msg {
            m::MavMessage::HEARTBEAT(h) => self.heartbeat_from(f, h, clock.now()),
            m::MavMessage::PARAM_VALUE(p) if self.is_vehicle(f) => {
                // Only the table's names: the cache (and the .params export)
                // never holds a name the vehicle cannot have.
                let Some(id) = p.param_id.to_str().ok().and_then(common::param::find) else { return };
                let name = common::param::PARAMS[id.0].name.to_string();
                self.param_count = Some(p.param_count);
                self.params.insert(
                    name,
                    ParamEntry {
                        value: p.param_value,
                        param_type: p.param_type,
                        index: p.param_index,
                        updated: clock.wall(),
                    },
                );
            }
            m::MavMessage::STATUSTEXT(s) if self.is_vehicle(f) => {
                if self.status_texts.len() == 64 {
                    self.status_texts.pop_front();
                }
                let text = s.text.to_str().unwrap_or("").to_string();
                self.status_texts.push_back((clock.wall(), s.severity as u8, text));
            }
            m::MavMessage::AUTOPILOT_VERSION(v) if self.is_vehicle(f) => self.version = Some(v.clone()),
            _ => {}
        }
    }

    /// The vehicle is the autopilot on the vehicle link: the first one
    /// heard there, another only once it has been silent for
    /// [`VEHICLE_SILENCE`]. Every other system is listed apart.
    fn heartbeat_from(&mut self, f: &Frame, h: &m::HEARTBEAT_DATA, now: Instant) {
        let autopilot = h.mavtype != m::MavType::MAV_TYPE_GCS && h.autopilot != m::MavAutopilot::MAV_AUTOPILOT_INVALID;
        let takes_over = |v: &Heartbeat| {
            (v.system_id, v.component_id) == (f.system_id, f.component_id) || now.duration_since(v.at) > VEHICLE_SILENCE
        };
        if autopilot && f.from_vehicle_link() && self.heartbeat.as_ref().is_none_or(takes_over) {
            self.others.remove(&f.system_id);
            self.heartbeat =
                Some(Heartbeat { system_id: f.system_id, component_id: f.component_id, data: h.clone(), at: now });
            return;
        }
        if self.heartbeat.as_ref().is_some_and(|v| v.system_id == f.system_id) {
            return;
        }
        if !self.others.contains_key(&f.system_id)
            && self.others.len() >= OTHERS_MAX
            && let Some(oldest) = self.others.iter().min_by_key(|(_, o)| o.at).map(|(k, _)| *k)
        {
            self.others.remove(&oldest);
        }
        self.others.insert(
            f.system_id,
            OtherSystem {
                component_id: f.component_id,
                mavtype: h.mavtype,
                autopilot: h.autopilot,
                endpoint: f.source,
                at: now,
            },
        );
    }

    /// From the vehicle: its system and component, on the vehicle link.
    fn is_vehicle(&self, f: &Frame) -> bool {
        f.from_vehicle_link()
            && self.heartbeat.as_ref().is_some_and(|h| (h.system_id, h.component_id) == (f.system_id, f.component_id))
    }
}

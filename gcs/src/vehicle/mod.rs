//! What the ground station knows of the vehicle and how it talks to it.
//!
//! [`Hub`] is the handle the API and the recorder share: it sends the
//! ground station's own messages through the router, subscribes to
//! everything the router sees, and holds the vehicle's state (identity,
//! heartbeat, parameter cache, status texts) kept by one task.

pub mod commands;
pub mod params;
pub mod setpoint;
pub mod store;

use crate::frame::Frame;
use crate::router::{INTERNAL, Inbound, Inlet, Route};
use mavlink::MessageData;
use mavlink::dialects::common as m;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};
use store::Store;
use tokio::sync::broadcast;

/// Component id of the ground station's messages (MAV_COMP_ID_MISSIONPLANNER).
pub const GCS_COMPONENT: u8 = 190;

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
#[derive(Debug, Default)]
pub struct VehicleState {
    pub heartbeat: Option<Heartbeat>,
    /// Systems other than the vehicle, by system id.
    pub others: BTreeMap<u8, OtherSystem>,
    pub params: BTreeMap<String, ParamEntry>,
    pub param_count: Option<u16>,
    pub status_texts: VecDeque<(SystemTime, u8, String)>,
}

impl VehicleState {
    pub fn armed(&self) -> bool {
        self.heartbeat.as_ref().is_some_and(|h| h.data.base_mode.contains(m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    }

    pub fn param(&self, name: &str) -> Option<&ParamEntry> {
        self.params.get(name)
    }

    fn update(&mut self, f: &Frame) {
        // Only these are decoded: every other frame passes untouched.
        const KEPT: [u32; 3] = [m::HEARTBEAT_DATA::ID, m::PARAM_VALUE_DATA::ID, m::STATUSTEXT_DATA::ID];
        if !KEPT.contains(&f.message_id) {
            return;
        }
        let Some(msg) = f.message() else { return };
        match msg {
            m::MavMessage::HEARTBEAT(h) => self.heartbeat_from(f, h),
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
                        updated: SystemTime::now(),
                    },
                );
            }
            m::MavMessage::STATUSTEXT(s) if self.is_vehicle(f) => {
                if self.status_texts.len() == 64 {
                    self.status_texts.pop_front();
                }
                let text = s.text.to_str().unwrap_or("").to_string();
                self.status_texts.push_back((SystemTime::now(), s.severity as u8, text));
            }
            _ => {}
        }
    }

    /// The vehicle is the autopilot on the vehicle link: the first one
    /// heard there, another only once it has been silent for
    /// [`VEHICLE_SILENCE`]. Every other system is listed apart.
    fn heartbeat_from(&mut self, f: &Frame, h: &m::HEARTBEAT_DATA) {
        let now = Instant::now();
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

/// Shared handle to the vehicle side of the ground station.
#[derive(Clone, Debug)]
pub struct Hub {
    to_router: Inlet,
    events: broadcast::Sender<Arc<Frame>>,
    pub store: Store,
    pub state: Arc<Mutex<VehicleState>>,
    system_id: u8,
    sequence: Arc<AtomicU8>,
    /// With a signing key, the station's frames are signed.
    signer: Option<crate::signing::Signer>,
    /// The attitude setpoint streamed to the vehicle ([`setpoint`]).
    pub held: setpoint::Held,
}

impl Hub {
    pub fn new(to_router: Inlet, events: broadcast::Sender<Arc<Frame>>, store: Store, system_id: u8) -> Self {
        let hub = Self {
            to_router,
            events,
            store,
            state: Default::default(),
            system_id,
            sequence: Default::default(),
            signer: None,
            held: Default::default(),
        };
        let (state, mut rx) = (hub.state.clone(), hub.subscribe());
        tokio::spawn(async move {
            loop {
                match rx.recv().await {
                    Ok(f) => state.lock().expect("vehicle state").update(&f),
                    Err(broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(broadcast::error::RecvError::Closed) => return,
                }
            }
        });
        hub
    }

    /// Sign every frame the station sends with this key.
    pub fn with_signer(mut self, signer: Option<crate::signing::Signer>) -> Self {
        self.signer = signer;
        self
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Frame>> {
        self.events.subscribe()
    }

    /// Send one of the ground station's messages through the router.
    pub async fn send(&self, msg: m::MavMessage) {
        self.send_checked(msg).await;
    }

    /// [`Hub::send`], saying whether the router still takes messages.
    pub async fn send_checked(&self, msg: m::MavMessage) -> bool {
        let seq = self.sequence.fetch_add(1, Ordering::Relaxed);
        let mut frame = Frame::encode(self.system_id, GCS_COMPONENT, seq, msg);
        if let Some(s) = &self.signer {
            s.sign(&mut frame.raw);
        }
        let frame = Arc::new(frame);
        self.to_router.send(Inbound { route: Route { endpoint: INTERNAL, peer: None }, frame }).await
    }

    /// The ground station's own system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// The vehicle's (system, component), once a heartbeat was seen.
    pub fn vehicle_id(&self) -> Option<(u8, u8)> {
        self.state.lock().expect("vehicle state").heartbeat.as_ref().map(|h| (h.system_id, h.component_id))
    }

    /// Wait until a frame matches `pred`, or `timeout` passes.
    pub async fn wait_for<T>(
        rx: &mut broadcast::Receiver<Arc<Frame>>,
        timeout: Duration,
        mut pred: impl FnMut(&Frame) -> Option<T>,
    ) -> Option<T> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            match tokio::time::timeout_at(deadline, rx.recv()).await {
                Err(_) => return None,
                Ok(Ok(f)) => {
                    if let Some(t) = pred(&f) {
                        return Some(t);
                    }
                }
                Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
                Ok(Err(broadcast::error::RecvError::Closed)) => return None,
            }
        }
    }

    /// The ground station's 1 Hz HEARTBEAT, which the vehicle's link-loss
    /// failsafe watches.
    pub fn spawn_heartbeat(&self) {
        let hub = self.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            loop {
                tick.tick().await;
                hub.send(m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: m::MavType::MAV_TYPE_GCS,
                    autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: m::MavModeFlag::empty(),
                    system_status: m::MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }))
                .await;
            }
        });
    }
}

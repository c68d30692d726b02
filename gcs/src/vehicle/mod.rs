//! What the ground station knows of the vehicle and how it talks to it.
//!
//! [`Hub`] is the handle the API and the recorder share: it sends the
//! ground station's own messages through the router, subscribes to
//! everything the router sees, and asks the [`store::Store`] actor for the
//! vehicle's state ([`state::VehicleState`]: identity, heartbeat, parameter
//! cache, status texts) and the latest messages.

pub mod commands;
pub mod params;
pub mod setpoint;
pub mod state;
pub mod store;

use crate::clock::Clock;
use crate::frame::Frame;
use crate::router::{INTERNAL, Inbound, Inlet, Route};
use mavlink::dialects::common as m;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Duration;
use store::Store;
use tokio::sync::broadcast;

pub use state::{Heartbeat, OTHERS_MAX, OtherSystem, ParamEntry, VEHICLE_SILENCE, VehicleState};

/// Component id of the ground station's messages (MAV_COMP_ID_MISSIONPLANNER).
pub const GCS_COMPONENT: u8 = 190;

/// Shared handle to the vehicle side of the ground station.
#[derive(Clone, Debug)]
pub struct Hub {
    to_router: Inlet,
    events: broadcast::Sender<Arc<Frame>>,
    pub store: Store,
    pub clock: Clock,
    system_id: u8,
    sequence: Arc<AtomicU8>,
    /// With a signing key, the station's frames are signed.
    signer: Option<crate::signing::Signer>,
    /// The attitude setpoint streamed to the vehicle ([`setpoint`]).
    pub held: setpoint::Held,
}

impl Hub {
    pub fn new(to_router: Inlet, events: broadcast::Sender<Arc<Frame>>, store: Store, system_id: u8) -> Self {
        let clock = store.clock();
        Self {
            to_router,
            events,
            store,
            clock,
            system_id,
            sequence: Default::default(),
            signer: None,
            held: Default::default(),
        }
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
        frame.received = self.clock.wall();
        let frame = Arc::new(frame);
        self.to_router.send(Inbound { route: Route { endpoint: INTERNAL, peer: None }, frame }).await
    }

    /// The ground station's own system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// The vehicle's (system, component), once a heartbeat was seen.
    pub async fn vehicle_id(&self) -> Option<(u8, u8)> {
        self.store.vehicle_id().await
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

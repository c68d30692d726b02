//! The station assembled: its endpoints around the router, the consumers
//! of what the router moves (the store, the telemetry log, rerun), and the
//! [`Hub`] the API and the records share, with the station's own tasks
//! (heartbeat, held setpoint, parameter fetcher). `main` builds it on
//! sockets with the routing thread; the in-process tests build it the same
//! way on queues, with routing as a task under tokio's paused clock.

use crate::clock::Clock;
use crate::config::LinkSpec;
use crate::frame::Frame;
use crate::router::{self, ChannelStats, EndpointStats, Inlet, InletRx, Tap, plane};
use crate::signing::Signer;
use crate::transport::{self, Wiring};
use crate::vehicle::{Hub, params, setpoint, store::Store};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc};

/// Frames queued into the router at most (the station's own, serial, TCP).
pub const INLET_CAPACITY: usize = 16384;
/// Frames the broadcast to the API's streams and waiters holds.
pub const EVENTS_CAPACITY: usize = 8192;

/// How the router runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Routing {
    /// Its own thread, owning the UDP sockets ([`plane::spawn`]).
    Thread,
    /// A task of the runtime, for queue endpoints only ([`plane::run_task`]).
    Task,
}

/// The station before it starts: endpoints and taps are added in order.
#[derive(Debug)]
pub struct Builder {
    routing: Routing,
    to_router: Inlet,
    inlet_rx: InletRx,
    endpoints: Vec<plane::Endpoint>,
    taps: Vec<Tap>,
    signer: Option<Signer>,
    peer_timeout: Duration,
}

/// The station running.
#[derive(Clone, Debug)]
pub struct Station {
    pub hub: Hub,
    /// Every endpoint's counters, by name, in order (the vehicle link first).
    pub endpoints: Vec<(String, Arc<EndpointStats>)>,
    /// The router's internal channels (dispatch, taps) and their drops.
    pub channels: Vec<(&'static str, Arc<ChannelStats>)>,
}

impl Builder {
    pub fn new(routing: Routing, signer: Option<Signer>, peer_timeout: Duration) -> std::io::Result<Self> {
        let (to_router, inlet_rx) = match routing {
            Routing::Thread => Inlet::new(INLET_CAPACITY)?,
            Routing::Task => Inlet::queue(INLET_CAPACITY),
        };
        Ok(Self { routing, to_router, inlet_rx, endpoints: Vec::new(), taps: Vec::new(), signer, peer_timeout })
    }

    /// The wiring of the next endpoint (numbered from 1, the vehicle link first).
    pub fn wiring(&self, name: String) -> Wiring {
        Wiring {
            id: self.endpoints.len() + 1,
            to_router: self.to_router.clone(),
            stats: Arc::new(EndpointStats::default()),
            peer_timeout: self.peer_timeout,
            signer: self.signer.clone(),
            name,
        }
    }

    /// Add the endpoint `wiring` was made for, with its outgoing side.
    pub fn endpoint(&mut self, wiring: Wiring, io: plane::Io) {
        assert_eq!(wiring.id, self.endpoints.len() + 1, "endpoints are added in the order of their wiring");
        self.endpoints.push(plane::Endpoint { wiring, io });
    }

    /// Open a link of `spec` as the next endpoint.
    pub fn open(&mut self, spec: &LinkSpec) -> std::io::Result<()> {
        let wiring = self.wiring(spec.to_string());
        let io = transport::open(spec, &wiring)?;
        self.endpoint(wiring, io);
        Ok(())
    }

    /// A consumer of every frame routed (bounded; it loses frames, counted, if it falls behind).
    pub fn tap(&mut self, name: &'static str) -> mpsc::Receiver<Arc<Frame>> {
        let (tap, rx) = Tap::new(name, router::TAP_CAPACITY);
        self.taps.push(tap);
        rx
    }

    /// Start routing, the store and the station's tasks; `system_id` is the station's own.
    pub fn start(mut self, system_id: u8, clock: Clock) -> std::io::Result<Station> {
        let store_rx = self.tap("store");
        let endpoints = self.endpoints.iter().map(|e| (e.wiring.name.clone(), e.wiring.stats.clone())).collect();
        let (events, _) = broadcast::channel(EVENTS_CAPACITY);
        let (outlet, outlet_rx) = router::Outlet::new(router::DISPATCH_CAPACITY);
        let mut channels: Vec<(&'static str, Arc<ChannelStats>)> = vec![("dispatch", outlet.stats.clone())];
        channels.extend(self.taps.iter().map(|t| (t.name, t.stats.clone())));
        match self.routing {
            Routing::Thread => plane::spawn(self.endpoints, self.inlet_rx, outlet)?,
            Routing::Task => {
                tokio::spawn(plane::run_task(self.endpoints, self.inlet_rx, outlet));
            }
        }
        tokio::spawn(router::dispatch(outlet_rx, events.clone(), self.taps));
        let hub = Hub::new(self.to_router, events, Store::spawn(store_rx, clock), system_id).with_signer(self.signer);
        hub.spawn_heartbeat();
        setpoint::spawn(hub.clone());
        params::spawn_fetcher(hub.clone());
        Ok(Station { hub, endpoints, channels })
    }
}

//! The MAVLink router: every frame from one endpoint goes to the others, as
//! mavlink-router does it. Never back to its source; a frame addressed to a
//! system goes only where that system has been seen (everywhere if it has
//! not been seen yet); broadcast frames go everywhere.
//!
//! Routing runs on a thread of its own ([`plane`]) that owns the UDP
//! sockets and moves raw frames between them in batches; serial, TCP and
//! the station's own frames enter through an [`Inlet`]. Every frame is then
//! handed, a batch at a time, to the ground station's own consumers (store,
//! records, API streams, telemetry log) by [`dispatch`] on the runtime.

use crate::frame::{Frame, Header};
use crate::sequence::SequenceLoss;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::SystemTime;
use tokio::sync::{broadcast, mpsc};

pub mod plane;

pub type EndpointId = usize;

/// The ground station's own messages enter the router from here.
pub const INTERNAL: EndpointId = 0;
/// The vehicle link (`--link`, or the built-in SITL) is the first endpoint.
pub const VEHICLE_LINK: EndpointId = 1;

/// Where a frame came from: an endpoint and, for UDP servers, the peer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Route {
    pub endpoint: EndpointId,
    pub peer: Option<SocketAddr>,
}

/// A frame entering the router.
#[derive(Clone, Debug)]
pub struct Inbound {
    pub route: Route,
    pub frame: Arc<Frame>,
}

/// Which peers of a multi-peer endpoint get a frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Peers {
    All,
    Only(Vec<SocketAddr>),
}

impl Peers {
    pub fn includes(&self, p: &SocketAddr) -> bool {
        match self {
            Peers::All => true,
            Peers::Only(v) => v.contains(p),
        }
    }
}

/// A frame leaving through an endpoint.
#[derive(Clone, Debug)]
pub struct Outbound {
    pub frame: Arc<Frame>,
    pub peers: Peers,
}

/// Counters of one endpoint, shared with its transport task and the API.
#[derive(Debug, Default)]
pub struct EndpointStats {
    pub rx_frames: AtomicU64,
    pub rx_bytes: AtomicU64,
    pub tx_frames: AtomicU64,
    pub tx_bytes: AtomicU64,
    pub tx_dropped: AtomicU64,
    pub crc_errors: AtomicU64,
    pub unknown_messages: AtomicU64,
    pub seq_gaps: AtomicU64,
    /// With a signing key: frames dropped for having no signature, a wrong
    /// one, or a replayed or stale timestamp.
    pub unsigned: AtomicU64,
    pub bad_signature: AtomicU64,
    pub replayed: AtomicU64,
    /// SETUP_SIGNING frames received (never forwarded).
    pub setup_signing_dropped: AtomicU64,
    /// UDP servers: datagrams from unknown addresses with no valid frame,
    /// peers dropped for a new one past the cap, and the peers now.
    pub ignored_datagrams: AtomicU64,
    pub peers_evicted: AtomicU64,
    /// UDP servers: newcomers turned away while every peer was established.
    pub peers_refused: AtomicU64,
    pub peers: AtomicU64,
    pub connected: AtomicBool,
    rate_mark: std::sync::Mutex<Option<RateMark>>,
}

/// (when, rx frames, tx frames, rx rate, tx rate) at the last rate reading.
type RateMark = (tokio::time::Instant, u64, u64, f64, f64);

impl EndpointStats {
    /// Frames per second in and out since the previous reading (readings
    /// closer than 0.5 s apart return the previous rates).
    pub fn rates(&self) -> (f64, f64) {
        let (rx, tx) = (self.rx_frames.load(Ordering::Relaxed), self.tx_frames.load(Ordering::Relaxed));
        let now = tokio::time::Instant::now();
        let mut mark = self.rate_mark.lock().expect("rate mark");
        match *mark {
            Some((t, _, _, rr, tr)) if now.duration_since(t).as_secs_f64() < 0.5 => (rr, tr),
            Some((t, r0, t0, _, _)) => {
                let dt = now.duration_since(t).as_secs_f64();
                let rates = ((rx - r0) as f64 / dt, (tx - t0) as f64 / dt);
                *mark = Some((now, rx, tx, rates.0, rates.1));
                rates
            }
            None => {
                *mark = Some((now, rx, tx, 0.0, 0.0));
                (0.0, 0.0)
            }
        }
    }
}

/// Frames a tap holds before it drops: a second at 16 k msg/s.
pub const TAP_CAPACITY: usize = 16384;

/// Counters of one internal channel, for `/api/v1/link`.
#[derive(Debug, Default)]
pub struct ChannelStats {
    pub capacity: usize,
    /// Frames dropped because the consumer had not kept up.
    pub dropped: AtomicU64,
}

impl ChannelStats {
    pub fn new(capacity: usize) -> Arc<Self> {
        Arc::new(Self { capacity, dropped: AtomicU64::new(0) })
    }
}

/// A consumer of every frame (message store, telemetry log, rerun): a
/// bounded queue. A consumer that falls behind loses frames, counted,
/// and never holds up the routing or grows memory.
#[derive(Debug)]
pub struct Tap {
    pub name: &'static str,
    tx: mpsc::Sender<Arc<Frame>>,
    pub stats: Arc<ChannelStats>,
}

impl Tap {
    pub fn new(name: &'static str, capacity: usize) -> (Self, mpsc::Receiver<Arc<Frame>>) {
        let (tx, rx) = mpsc::channel(capacity);
        (Self { name, tx, stats: ChannelStats::new(capacity) }, rx)
    }

    fn send(&self, frame: Arc<Frame>) {
        if let Err(mpsc::error::TrySendError::Full(_)) = self.tx.try_send(frame) {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Routes remembered per system, the most recent first: a system reached
/// through many spoofed addresses cannot grow the table.
pub const ROUTES_PER_SYSTEM: usize = 8;

/// Senders whose losses are counted per endpoint; past this a new one is
/// not (a sweep of spoofed ids cannot grow the table).
pub const SOURCES_COUNTED: usize = 4096;

/// Routing state: where each system has been seen, and each sender's
/// losses on each endpoint.
#[derive(Debug)]
pub struct Table {
    /// Routes by system id.
    seen: Vec<Vec<Route>>,
    losses: BTreeMap<(EndpointId, u8, u8), SequenceLoss>,
}

impl Default for Table {
    fn default() -> Self {
        Self { seen: vec![Vec::new(); 256], losses: BTreeMap::new() }
    }
}

impl Table {
    /// Learn from a frame; returns the change in frames lost on its
    /// endpoint (negative when a late frame fills a gap counted before):
    /// a duplicate or a reordered frame is no loss.
    pub fn learn(&mut self, route: Route, frame: &Frame) -> i64 {
        self.learn_header(route, &frame.header())
    }

    /// [`Self::learn`] from a header alone.
    pub fn learn_header(&mut self, route: Route, frame: &Header) -> i64 {
        // The ground station's own system is learned too: replies to it stay inside.
        let routes = &mut self.seen[frame.system_id as usize];
        match routes.iter().position(|r| *r == route) {
            Some(0) => {}
            Some(i) => routes[..=i].rotate_right(1),
            None => {
                routes.insert(0, route);
                routes.truncate(ROUTES_PER_SYSTEM);
            }
        }
        let key = (route.endpoint, frame.system_id, frame.component_id);
        let full = self.losses.len() >= SOURCES_COUNTED;
        let loss = match self.losses.get_mut(&key) {
            Some(l) => l,
            None if full => return 0,
            None => self.losses.entry(key).or_default(),
        };
        let before = loss.lost();
        loss.see(frame.sequence);
        loss.lost() as i64 - before as i64
    }

    /// Destinations of a frame from `from`: (endpoint, peers) pairs.
    pub fn destinations(&self, from: Route, frame: &Frame, endpoints: &[EndpointId]) -> Vec<(EndpointId, Peers)> {
        let mut out = Vec::new();
        self.destinations_into(from, frame, endpoints, &mut out);
        out
    }

    /// [`Self::destinations`] into `out` (cleared first): the router reuses one buffer.
    pub fn destinations_into(
        &self,
        from: Route,
        frame: &Frame,
        endpoints: &[EndpointId],
        out: &mut Vec<(EndpointId, Peers)>,
    ) {
        self.destinations_of(from, frame.target().0, endpoints, out);
    }

    /// [`Self::destinations_into`] for a frame addressed to system `target_sys` (0: everyone).
    pub fn destinations_of(
        &self,
        from: Route,
        target_sys: u8,
        endpoints: &[EndpointId],
        out: &mut Vec<(EndpointId, Peers)>,
    ) {
        out.clear();
        let targeted = Some(&self.seen[target_sys as usize]).filter(|r| target_sys != 0 && !r.is_empty());
        for &ep in endpoints {
            let peers = match targeted {
                Some(routes) => {
                    let here: Vec<SocketAddr> =
                        routes.iter().filter(|r| r.endpoint == ep && *r != &from).filter_map(|r| r.peer).collect();
                    let whole = routes.iter().any(|r| r.endpoint == ep && r.peer.is_none() && *r != from);
                    if whole {
                        Peers::All
                    } else if !here.is_empty() {
                        Peers::Only(here)
                    } else {
                        continue;
                    }
                }
                // Never back out of the endpoint it came in on, even to the
                // other peers of a UDP server (as mavlink-router): no peer's
                // broadcast is multiplied by the number of peers.
                None if from.endpoint == ep => continue,
                None => Peers::All,
            };
            if ep == from.endpoint && from.peer.is_none() {
                continue;
            }
            out.push((ep, peers));
        }
    }
}

/// A batch of routed frames for the ground station's own consumers: their
/// bytes in one buffer, handed over from the routing thread at most every
/// [`plane::PUBLISH_EVERY`], so the runtime wakes once per batch, not once
/// per frame.
#[derive(Debug, Default)]
pub struct Batch {
    bytes: Vec<u8>,
    slots: Vec<Slot>,
}

#[derive(Debug)]
struct Slot {
    start: usize,
    len: usize,
    header: Header,
    source: EndpointId,
    received: SystemTime,
    /// Frames that entered as [`Frame`]s (the station's own, serial, TCP) stay that one.
    whole: Option<Arc<Frame>>,
    /// The message, where routing decoded it (one with target fields).
    message: Option<mavlink::dialects::common::MavMessage>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The bytes of every frame, one after the other.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Add a frame; returns where its bytes start in [`Self::bytes`].
    pub fn push(&mut self, raw: &[u8], header: Header, source: EndpointId, received: SystemTime) -> usize {
        let start = self.bytes.len();
        self.bytes.extend_from_slice(raw);
        self.slots.push(Slot { start, len: raw.len(), header, source, received, whole: None, message: None });
        start
    }

    /// Keep frame `i`'s decoded message for its consumers.
    pub fn set_message(&mut self, i: usize, message: mavlink::dialects::common::MavMessage) {
        self.slots[i].message = Some(message);
    }

    /// Add a frame that is already a [`Frame`].
    pub fn push_frame(&mut self, frame: Arc<Frame>) -> usize {
        let start = self.push(&frame.raw, frame.header(), frame.source, frame.received);
        self.slots.last_mut().expect("just pushed").whole = Some(frame);
        start
    }

    /// Frame `i`'s header, where it came from, and its bytes' span.
    pub fn slot(&self, i: usize) -> (Header, EndpointId, usize, usize) {
        let s = &self.slots[i];
        (s.header, s.source, s.start, s.len)
    }

    /// Frame `i` as a [`Frame`], made on first use.
    pub fn frame(&mut self, i: usize) -> Arc<Frame> {
        let s = &mut self.slots[i];
        s.whole
            .get_or_insert_with(|| {
                let raw = self.bytes[s.start..s.start + s.len].to_vec();
                Arc::new(Frame::with_message(raw, s.header, s.source, s.received, s.message.take()))
            })
            .clone()
    }
}

/// Frames waiting for the station's consumers before new batches are
/// dropped (counted): a runtime held up cannot grow memory.
pub const DISPATCH_CAPACITY: usize = 16384;

/// The routing thread's side of the hand-over to the runtime.
#[derive(Debug)]
pub struct Outlet {
    tx: mpsc::Sender<Batch>,
    queued: Arc<AtomicUsize>,
    pub stats: Arc<ChannelStats>,
}

/// The runtime's side: batches to [`dispatch`].
#[derive(Debug)]
pub struct OutletRx {
    rx: mpsc::Receiver<Batch>,
    queued: Arc<AtomicUsize>,
}

impl Outlet {
    pub fn new(capacity: usize) -> (Self, OutletRx) {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        let queued = Arc::new(AtomicUsize::new(0));
        (Self { tx, queued: queued.clone(), stats: ChannelStats::new(capacity) }, OutletRx { rx, queued })
    }

    /// Hand a batch over, or drop it (counted) when the consumers are that far behind.
    pub fn publish(&self, batch: Batch) {
        let n = batch.len();
        if self.queued.load(Ordering::Relaxed) + n > self.stats.capacity {
            self.stats.dropped.fetch_add(n as u64, Ordering::Relaxed);
            return;
        }
        self.queued.fetch_add(n, Ordering::Relaxed);
        if self.tx.try_send(batch).is_err() {
            self.queued.fetch_sub(n, Ordering::Relaxed);
            self.stats.dropped.fetch_add(n as u64, Ordering::Relaxed);
        }
    }
}

/// Give every routed frame to the taps and the event subscribers, batch by
/// batch, until the routing thread is gone.
pub async fn dispatch(mut from: OutletRx, events: broadcast::Sender<Arc<Frame>>, taps: Vec<Tap>) {
    while let Some(mut batch) = from.rx.recv().await {
        for i in 0..batch.len() {
            let frame = batch.frame(i);
            for t in &taps {
                t.send(frame.clone());
            }
            let _ = events.send(frame);
        }
        from.queued.fetch_sub(batch.len(), Ordering::Relaxed);
    }
}

/// Frames entering the router from the runtime (the station's own, serial
/// and TCP links): a bounded queue, and a wake-up of the routing thread.
#[derive(Clone, Debug)]
pub struct Inlet {
    tx: mpsc::Sender<Inbound>,
    wake: Option<Arc<Wake>>,
}

#[derive(Debug)]
struct Wake {
    /// Set while a wake-up is on its way: one per burst, not per frame.
    pending: AtomicBool,
    tx: std::os::unix::net::UnixDatagram,
}

/// The routing thread's side of an [`Inlet`].
#[derive(Debug)]
pub struct InletRx {
    pub rx: mpsc::Receiver<Inbound>,
    wake: Option<(Arc<Wake>, std::os::unix::net::UnixDatagram)>,
}

impl Inlet {
    /// An inlet with a wake-up for the routing thread.
    pub fn new(capacity: usize) -> std::io::Result<(Self, InletRx)> {
        let (tx, rx) = mpsc::channel(capacity);
        let (wtx, wrx) = std::os::unix::net::UnixDatagram::pair()?;
        wtx.set_nonblocking(true)?;
        wrx.set_nonblocking(true)?;
        let wake = Arc::new(Wake { pending: AtomicBool::new(false), tx: wtx });
        Ok((Self { tx, wake: Some(wake.clone()) }, InletRx { rx, wake: Some((wake, wrx)) }))
    }

    /// An inlet without the wake-up, for a routing task of the runtime
    /// ([`plane::run_task`]), which waits on the queue itself.
    pub fn queue(capacity: usize) -> (Self, InletRx) {
        let (tx, rx) = mpsc::channel(capacity);
        (Self { tx, wake: None }, InletRx { rx, wake: None })
    }

    /// An inlet that only queues (what a test reads back).
    pub fn queue_only(tx: mpsc::Sender<Inbound>) -> Self {
        Self { tx, wake: None }
    }

    /// Queue a frame (waiting while the queue is full); false once the router is gone.
    pub async fn send(&self, inbound: Inbound) -> bool {
        if self.tx.send(inbound).await.is_err() {
            return false;
        }
        if let Some(w) = &self.wake
            && !w.pending.swap(true, Ordering::AcqRel)
        {
            // A full socket means a wake-up is already waiting.
            let _ = w.tx.send(&[1]);
        }
        true
    }
}

impl InletRx {
    /// The descriptor that becomes readable when frames are queued.
    pub fn wake_fd(&self) -> Option<std::os::fd::RawFd> {
        use std::os::fd::AsRawFd;
        self.wake.as_ref().map(|(_, r)| r.as_raw_fd())
    }

    /// Clear the wake-up, then take what is queued (up to `max`).
    pub fn drain(&mut self, out: &mut Vec<Inbound>, max: usize) {
        if let Some((w, r)) = &self.wake {
            let mut b = [0u8; 16];
            while r.recv(&mut b).is_ok() {}
            w.pending.store(false, Ordering::Release);
        }
        while out.len() < max {
            match self.rx.try_recv() {
                Ok(i) => out.push(i),
                Err(_) => break,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common as m;

    fn frame(sys: u8, msg: m::MavMessage) -> Frame {
        Frame::encode(sys, 1, 0, msg)
    }

    fn addr(p: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], p))
    }

    #[test]
    fn broadcasts_go_everywhere_but_back() {
        let mut t = Table::default();
        let vehicle = Route { endpoint: 1, peer: None };
        let hb = frame(1, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default()));
        t.learn(vehicle, &hb);
        let d = t.destinations(vehicle, &hb, &[1, 2, 3]);
        assert_eq!(d, vec![(2, Peers::All), (3, Peers::All)]);
        // From a peer of a UDP server: not back into that server, so a
        // broadcast is never sent once per peer.
        let client = Route { endpoint: 3, peer: Some(addr(5000)) };
        let d = t.destinations(client, &hb, &[1, 2, 3]);
        assert_eq!(d, vec![(1, Peers::All), (2, Peers::All)]);
    }

    #[test]
    fn a_system_seen_through_many_addresses_keeps_only_its_latest_routes() {
        let mut t = Table::default();
        let hb = frame(255, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default()));
        for port in 0..10_000 {
            t.learn(Route { endpoint: 3, peer: Some(addr(port)) }, &hb);
        }
        let routes = &t.seen[255];
        assert_eq!(routes.len(), ROUTES_PER_SYSTEM);
        assert_eq!(routes[0].peer, Some(addr(9_999)), "the most recent first");
        // Seen again, a route moves to the front without growing the list.
        t.learn(Route { endpoint: 3, peer: Some(addr(9_995)) }, &hb);
        assert_eq!((t.seen[255].len(), t.seen[255][0].peer), (ROUTES_PER_SYSTEM, Some(addr(9_995))));
    }

    #[test]
    fn targeted_frames_go_only_where_the_target_was_seen() {
        let mut t = Table::default();
        let vehicle = Route { endpoint: 1, peer: None };
        t.learn(vehicle, &frame(1, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default())));
        let set = frame(
            255,
            m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 }),
        );
        let from = Route { endpoint: 3, peer: Some(addr(5000)) };
        t.learn(from, &set);
        assert_eq!(t.destinations(from, &set, &[1, 2, 3]), vec![(1, Peers::All)]);
        // A reply targeted at the client's system goes to that client only.
        let reply_to = frame(
            1,
            m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
                command: m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                target_system: 255,
                ..Default::default()
            }),
        );
        assert_eq!(reply_to.target(), (255, 0), "COMMAND_ACK's target is a MAVLink 2 extension field");
        assert_eq!(t.destinations(vehicle, &reply_to, &[1, 2, 3]), vec![(3, Peers::Only(vec![addr(5000)]))]);
        // Unknown target: every other endpoint.
        let unknown = frame(
            255,
            m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_system: 42, target_component: 0 }),
        );
        assert_eq!(t.destinations(from, &unknown, &[1, 2, 3]), vec![(1, Peers::All), (2, Peers::All)]);
    }

    #[test]
    fn routing_a_frame_without_a_target_decodes_nothing() {
        let mut t = Table::default();
        let mut raw = Vec::new();
        let att = m::MavMessage::ATTITUDE(m::ATTITUDE_DATA { roll: 0.5, ..Default::default() });
        mavlink::write_v2_msg(&mut raw, mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 }, &att)
            .unwrap();
        let mut d = fc::link::framer::Decoder::default();
        let mut got = Vec::new();
        d.push(&raw, |f| got.push(Frame::from_checked(&f)));
        let f = &got[0];
        let vehicle = Route { endpoint: 1, peer: None };
        t.learn(vehicle, f);
        assert_eq!(t.destinations(vehicle, f, &[1, 2, 3]), vec![(2, Peers::All), (3, Peers::All)]);
        assert_eq!(f.name(), "ATTITUDE");
        assert!(!f.is_decoded(), "routing decoded a frame with no target");
        assert!(matches!(f.message(), Some(m::MavMessage::ATTITUDE(a)) if a.roll == 0.5));
        assert!(f.is_decoded());
    }

    #[test]
    fn a_tap_that_falls_behind_drops_and_counts_never_blocks() {
        let (tap, mut rx) = Tap::new("store", 2);
        let hb = Arc::new(frame(1, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default())));
        for _ in 0..5 {
            tap.send(hb.clone());
        }
        assert_eq!(tap.stats.dropped.load(Ordering::Relaxed), 3);
        assert!(rx.try_recv().is_ok() && rx.try_recv().is_ok() && rx.try_recv().is_err());
        assert_eq!(tap.stats.capacity, 2);
    }

    #[test]
    fn a_frame_is_serialised_once_for_every_stream() {
        let hb = Arc::new(frame(1, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default())));
        let (a, b) = (hb.clone(), hb.clone());
        let text = crate::api::shapes::stream_text;
        assert!(std::ptr::eq(text(&a), text(&b)), "each stream made its own copy");
        let v: serde_json::Value = serde_json::from_str(text(&a)).unwrap();
        assert_eq!((v["name"].as_str(), v["system_id"].as_u64()), (Some("HEARTBEAT"), Some(1)));
    }

    #[test]
    fn sequence_gaps_are_counted_per_source() {
        let mut t = Table::default();
        let r = Route { endpoint: 1, peer: None };
        let mut f = frame(1, m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default()));
        assert_eq!(t.learn(r, &f), 0);
        f.sequence = 1;
        assert_eq!(t.learn(r, &f), 0);
        f.sequence = 5;
        assert_eq!(t.learn(r, &f), 3);
        f.sequence = 5; // a duplicate: no loss
        assert_eq!(t.learn(r, &f), 0);
        f.sequence = 3; // late: one of the three counted comes after all
        assert_eq!(t.learn(r, &f), -1);
    }
}

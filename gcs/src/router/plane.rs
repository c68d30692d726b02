//! The routing thread: one loop, as mavlink-router's, that owns the UDP
//! endpoints and moves raw frames between them without the async runtime.
//!
//! Each turn waits in `poll` for a readable socket or the [`Inlet`]'s
//! wake-up, takes every waiting datagram with `recvmmsg`, decodes and
//! routes each frame, and sends each socket's share with one `sendmmsg`.
//! Frames are copied once, into the turn's [`Batch`] (no allocation per
//! frame); the batch goes to the station's consumers at most every
//! [`PUBLISH_EVERY`], and at once when the link falls quiet. After a busy
//! turn the thread rests [`REST`] so that the next turn finds several
//! datagrams: at 30 k msg/s that is a handful of system calls per batch
//! instead of four per frame, for at most that much added latency.

use super::{Batch, EndpointId, Inbound, InletRx, Outbound, Outlet, Peers, Route, Table};
use crate::transport::Wiring;
use crate::transport::mmsg::{RecvBatch, SendBatch};
use crate::transport::udp::UdpEndpoint;
use std::os::fd::AsRawFd;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant, SystemTime};
use tokio::sync::mpsc;

/// Longest wait before consumers get what was routed, while traffic flows.
pub const PUBLISH_EVERY: Duration = Duration::from_millis(1);
/// Rest after a turn that moved frames, so that the next one takes a batch.
pub const REST: Duration = Duration::from_micros(200);
/// Datagrams taken per `recvmmsg`, and calls per socket per turn (fairness
/// between endpoints under a flood).
const RECV_BATCH: usize = 32;
const RECV_CALLS: usize = 4;
/// Frames taken from the inlet per turn.
const INLET_BATCH: usize = 4096;
/// Peers of UDP servers are swept for silence this often.
const SWEEP_EVERY: Duration = Duration::from_millis(250);

/// How an endpoint's frames leave.
#[derive(Debug)]
pub enum Io {
    /// A UDP socket, sent to from the routing thread.
    Udp(UdpEndpoint),
    /// The queue of a serial or TCP link's task.
    Queue(mpsc::Sender<Outbound>),
}

/// An endpoint as the routing thread sees it.
#[derive(Debug)]
pub struct Endpoint {
    pub wiring: Wiring,
    pub io: Io,
}

/// Start the routing thread.
pub fn spawn(endpoints: Vec<Endpoint>, inlet: InletRx, outlet: Outlet) -> std::io::Result<()> {
    std::thread::Builder::new().name("router".into()).spawn(move || Plane::new(endpoints, inlet, outlet).run())?;
    Ok(())
}

/// The routing loop as a task of the runtime, for endpoints that are all
/// queues (no sockets): the in-process station of the tests, whose paused
/// clock must see every step (a thread of its own would let it run ahead).
pub async fn run_task(endpoints: Vec<Endpoint>, inlet: InletRx, outlet: Outlet) {
    assert!(endpoints.iter().all(|e| matches!(e.io, Io::Queue(_))), "a socket needs the routing thread");
    let mut plane = Plane::new(endpoints, inlet, outlet);
    let mut inbound = Vec::with_capacity(256);
    loop {
        let Some(first) = plane.inlet.rx.recv().await else { return };
        inbound.push(first);
        plane.inlet.drain(&mut inbound, INLET_BATCH);
        for Inbound { route, frame } in inbound.drain(..) {
            plane.batch.push_frame(frame);
            plane.route(plane.batch.len() - 1, route);
        }
        plane.outlet.publish(std::mem::take(&mut plane.batch));
    }
}

struct Plane {
    endpoints: Vec<Endpoint>,
    ids: Vec<EndpointId>,
    inlet: InletRx,
    outlet: Outlet,
    table: Table,
    batch: Batch,
    sends: Vec<SendBatch>,
    dest: Vec<(EndpointId, Peers)>,
}

impl Plane {
    fn new(endpoints: Vec<Endpoint>, inlet: InletRx, outlet: Outlet) -> Self {
        for (i, e) in endpoints.iter().enumerate() {
            assert_eq!(e.wiring.id, i + 1, "endpoints are numbered from 1 in order");
        }
        Self {
            ids: endpoints.iter().map(|e| e.wiring.id).collect(),
            sends: endpoints.iter().map(|_| SendBatch::default()).collect(),
            endpoints,
            inlet,
            outlet,
            table: Table::default(),
            batch: Batch::default(),
            dest: Vec::new(),
        }
    }

    fn run(mut self) {
        set_timer_slack();
        ask_for_a_short_slice();
        let mut recv = RecvBatch::new(RECV_BATCH);
        let mut inbound = Vec::with_capacity(256);
        let udp: Vec<usize> =
            (0..self.endpoints.len()).filter(|&i| matches!(self.endpoints[i].io, Io::Udp(_))).collect();
        let mut fds: Vec<libc::pollfd> = udp
            .iter()
            .map(|&i| match &self.endpoints[i].io {
                Io::Udp(u) => u.sock.as_raw_fd(),
                Io::Queue(_) => unreachable!(),
            })
            .chain(self.inlet.wake_fd())
            .map(|fd| libc::pollfd { fd, events: libc::POLLIN, revents: 0 })
            .collect();
        let mut last_publish = Instant::now();
        let mut next_sweep = last_publish + SWEEP_EVERY;
        // More queued on the inlet than one turn takes: the next turn goes on without a wake-up.
        let mut inlet_left = false;
        loop {
            let now = Instant::now();
            let timeout = if self.batch.is_empty() && !inlet_left {
                next_sweep.saturating_duration_since(now)
            } else {
                Duration::ZERO
            };
            // SAFETY: `fds` is a live array of pollfd of the length given.
            let ready = unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as _, timeout.as_millis().min(1000) as _) };
            let now = Instant::now();
            let wall = SystemTime::now();
            let mut busy = false;
            if ready > 0 {
                for (k, &i) in udp.iter().enumerate() {
                    if fds[k].revents != 0 {
                        busy |= self.receive(i, &mut recv, now, wall);
                    }
                }
                if fds.len() > udp.len() && fds[udp.len()].revents != 0 {
                    inlet_left = true;
                }
            }
            if inlet_left || self.inlet.wake_fd().is_none() {
                self.inlet.drain(&mut inbound, INLET_BATCH);
                inlet_left = inbound.len() == INLET_BATCH;
            }
            busy |= !inbound.is_empty();
            for Inbound { route, frame } in inbound.drain(..) {
                self.batch.push_frame(frame);
                self.route(self.batch.len() - 1, route);
            }
            self.flush();
            if !self.batch.is_empty() && (!busy || now.duration_since(last_publish) >= PUBLISH_EVERY) {
                self.outlet.publish(std::mem::take(&mut self.batch));
                last_publish = now;
            }
            if now >= next_sweep {
                for e in &mut self.endpoints {
                    if let Io::Udp(u) = &mut e.io {
                        u.sweep(&e.wiring, now);
                    }
                }
                next_sweep = now + SWEEP_EVERY;
            }
            if busy {
                std::thread::sleep(REST);
            }
        }
    }

    /// Take what waits on endpoint `i`'s socket and route it; whether anything came.
    fn receive(&mut self, i: usize, recv: &mut RecvBatch, now: Instant, wall: SystemTime) -> bool {
        let mut any = false;
        for _ in 0..RECV_CALLS {
            let Io::Udp(u) = &self.endpoints[i].io else { return any };
            // An error is an ICMP report from a peer that went away: nothing to read.
            let n = recv.recv(&u.sock).unwrap_or(0);
            any |= n > 0;
            for d in 0..n {
                let (bytes, from) = recv.get(d);
                let Some(from) = from else { continue };
                let first = self.batch.len();
                let Endpoint { wiring, io: Io::Udp(u) } = &mut self.endpoints[i] else { return any };
                let (batch, id) = (&mut self.batch, wiring.id);
                u.receive(wiring, from, bytes, now, |f| {
                    batch.push(f.raw, (&f).into(), id, wall);
                });
                let route = Route { endpoint: id, peer: u.peer_of(from) };
                for slot in first..self.batch.len() {
                    self.route(slot, route);
                }
            }
            if n < RECV_BATCH {
                break;
            }
        }
        any
    }

    /// Learn from frame `slot` of the batch and queue it for its destinations.
    fn route(&mut self, slot: usize, route: Route) {
        let (header, _, start, len) = self.batch.slot(slot);
        let gap = self.table.learn_header(route, &header);
        if gap != 0
            && let Some(e) = route.endpoint.checked_sub(1).and_then(|i| self.endpoints.get(i))
        {
            let c = &e.wiring.stats.seq_gaps;
            if gap > 0 {
                c.fetch_add(gap as u64, Ordering::Relaxed);
            } else {
                c.fetch_sub(gap.unsigned_abs(), Ordering::Relaxed);
            }
        }
        let raw = &self.batch.bytes()[start..start + len];
        let payload_at = if header.version == mavlink::MavlinkVersion::V2 { 10 } else { 6 };
        let payload = raw.get(payload_at..payload_at + raw.get(1).copied().unwrap_or(0) as usize).unwrap_or(&[]);
        let message = crate::frame::targeted_message(header.version, header.message_id, payload);
        let (target, _) = crate::frame::target_of(message.as_ref());
        if let Some(m) = message {
            self.batch.set_message(slot, m);
        }
        self.table.destinations_of(route, target, &self.ids, &mut self.dest);
        let mut whole: Option<Arc<crate::frame::Frame>> = None;
        for (ep, peers) in self.dest.drain(..) {
            let i = ep - 1;
            match &self.endpoints[i].io {
                Io::Udp(u) => {
                    let s = &mut self.sends[i];
                    u.targets(&peers, |a| s.push(a, start, len));
                }
                Io::Queue(tx) => {
                    let frame = whole.get_or_insert_with(|| self.batch.frame(slot)).clone();
                    if tx.try_send(Outbound { frame, peers }).is_err() {
                        self.endpoints[i].wiring.stats.tx_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }

    /// Send what each UDP endpoint has queued, one call per socket.
    fn flush(&mut self) {
        for (i, s) in self.sends.iter_mut().enumerate() {
            if s.is_empty() {
                continue;
            }
            let Endpoint { wiring, io: Io::Udp(u) } = &self.endpoints[i] else { continue };
            let queued = s.len();
            let (sent, bytes) = s.flush(&u.sock, self.batch.bytes());
            let st = &wiring.stats;
            st.tx_frames.fetch_add(sent as u64, Ordering::Relaxed);
            st.tx_bytes.fetch_add(bytes as u64, Ordering::Relaxed);
            if sent < queued {
                st.tx_dropped.fetch_add((queued - sent) as u64, Ordering::Relaxed);
            }
        }
    }
}

/// The scheduler slice this thread asks for: on a busy machine a waking
/// routing thread then runs within about this, not after the base slice
/// (3 ms) of whatever holds the CPU.
const SLICE: Duration = Duration::from_micros(100);

/// Linux 6.12 and later take a custom slice for normal threads
/// (`sched_setattr`'s `sched_runtime`); it gives no more CPU, only sooner,
/// and needs no privilege. Older kernels refuse it, and nothing changes.
fn ask_for_a_short_slice() {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct SchedAttr {
            size: u32,
            policy: u32,
            flags: u64,
            nice: i32,
            priority: u32,
            runtime: u64,
            deadline: u64,
            period: u64,
            util_min: u32,
            util_max: u32,
        }
        // SAFETY: getpriority and sched_setattr on the calling thread, with a
        // sched_attr of the size it states.
        unsafe {
            let nice = libc::getpriority(libc::PRIO_PROCESS, 0);
            let attr = SchedAttr {
                size: std::mem::size_of::<SchedAttr>() as u32,
                policy: libc::SCHED_OTHER as u32,
                flags: 0,
                nice,
                priority: 0,
                runtime: SLICE.as_nanos() as u64,
                deadline: 0,
                period: 0,
                util_min: 0,
                util_max: 0,
            };
            libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0);
        }
    }
}

/// Sleeps of [`REST`] end within microseconds of it, not the default 50 us late.
fn set_timer_slack() {
    #[cfg(target_os = "linux")]
    // SAFETY: PR_SET_TIMERSLACK takes a value in nanoseconds and touches only this thread.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 10_000 as libc::c_ulong);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Frame;
    use crate::router::{EndpointStats, INTERNAL, Inlet};
    use mavlink::dialects::common as m;
    use std::net::{SocketAddr, UdpSocket};

    fn raw(sys: u8, seq: u8, msg: m::MavMessage) -> Vec<u8> {
        Frame::encode(sys, 1, seq, msg).raw
    }

    fn server(id: usize, inlet: &Inlet) -> (Endpoint, SocketAddr) {
        let u = UdpEndpoint::server("127.0.0.1:0".parse().unwrap(), Duration::from_secs(10)).unwrap();
        let addr = u.sock.local_addr().unwrap();
        let wiring = Wiring {
            id,
            to_router: inlet.clone(),
            stats: Arc::new(EndpointStats::default()),
            peer_timeout: Duration::from_secs(10),
            signer: None,
            name: format!("udpin:{addr}"),
        };
        (Endpoint { wiring, io: Io::Udp(u) }, addr)
    }

    fn client() -> UdpSocket {
        let s = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::DGRAM, None).unwrap();
        // The whole burst waits in the kernel until the test reads it.
        s.set_recv_buffer_size(8 << 20).unwrap();
        s.bind(&SocketAddr::from(([127, 0, 0, 1], 0)).into()).unwrap();
        let s: UdpSocket = s.into();
        s.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
        s
    }

    /// Messages received until `n` or a silence, with their ids.
    fn take(s: &UdpSocket, n: usize) -> Vec<(u32, Vec<u8>)> {
        let mut got = Vec::new();
        let mut buf = [0u8; 2048];
        while got.len() < n {
            let Ok(len) = s.recv(&mut buf) else { break };
            let d = &buf[..len];
            got.push((u32::from_le_bytes([d[7], d[8], d[9], 0]), d.to_vec()));
        }
        got
    }

    #[test]
    fn frames_queued_past_one_turns_take_are_all_routed_without_another_wake_up() {
        let (inlet, inlet_rx) = Inlet::new(3 * INLET_BATCH).unwrap();
        let (outlet, mut outlet_rx) = Outlet::new(1 << 16);
        let (ep, _) = server(1, &inlet);
        let n = 2 * INLET_BATCH + 10;
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        rt.block_on(async {
            for i in 0..n {
                let hb = m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default());
                let frame = Arc::new(Frame::encode(254, 190, i as u8, hb));
                assert!(inlet.send(Inbound { route: Route { endpoint: INTERNAL, peer: None }, frame }).await);
            }
        });
        // One wake-up was sent for all of them; the thread starts only now.
        spawn(vec![ep], inlet_rx, outlet).unwrap();
        let mut seen = 0;
        while seen < n {
            seen += outlet_rx.rx.blocking_recv().expect("the routing thread runs").len();
        }
        assert_eq!(seen, n);
    }

    #[test]
    fn a_burst_is_routed_whole_and_in_order_and_reaches_the_station_in_batches() {
        let (inlet, inlet_rx) = Inlet::new(64).unwrap();
        let (outlet, mut outlet_rx) = Outlet::new(1 << 16);
        let (vehicle_ep, vehicle_at) = server(1, &inlet);
        let (gcs_ep, gcs_at) = server(2, &inlet);
        spawn(vec![vehicle_ep, gcs_ep], inlet_rx, outlet).unwrap();
        let (vehicle, ground) = (client(), client());
        let hb = || m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default());
        ground.send_to(&raw(255, 0, hb()), gcs_at).unwrap();
        // The ground station is a peer before the vehicle speaks.
        std::thread::sleep(Duration::from_millis(100));
        vehicle.send_to(&raw(1, 0, hb()), vehicle_at).unwrap();
        assert_eq!(take(&ground, 1)[0].0, 0, "the vehicle's HEARTBEAT reaches the ground station");
        let n = 2000;
        let frames: Vec<Vec<u8>> = (0..n)
            .map(|i| {
                let roll = i as f32 * 1e-3;
                raw(1, (i + 1) as u8, m::MavMessage::ATTITUDE(m::ATTITUDE_DATA { roll, ..Default::default() }))
            })
            .collect();
        // Read while the burst goes out: the kernel may cap the test's buffer.
        let reader = {
            let ground = ground.try_clone().unwrap();
            std::thread::spawn(move || take(&ground, n))
        };
        for (i, f) in frames.iter().enumerate() {
            vehicle.send_to(f, vehicle_at).unwrap();
            // About 100 k msg/s: a kernel's default socket buffers hold it.
            if i % 100 == 99 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let got = reader.join().unwrap();
        assert_eq!(got.len(), n, "every frame of the burst arrived");
        assert!(got.iter().zip(&frames).all(|((_, g), f)| g == f), "byte for byte, in order");
        // The station's consumers saw every frame, in fewer hand-overs than frames.
        let (mut seen, mut batches) = (0, 0);
        while seen < n + 2 {
            let b = outlet_rx.rx.blocking_recv().expect("the routing thread runs");
            seen += b.len();
            batches += 1;
        }
        assert_eq!(seen, n + 2);
        assert!(batches < n / 4, "{batches} hand-overs for {n} frames: not batched");

        // A frame with a target is decoded once, by routing: its consumers get the message.
        let req =
            m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 });
        ground.send_to(&raw(255, 1, req), gcs_at).unwrap();
        assert_eq!(take(&vehicle, 1).first().map(|g| g.0), Some(21), "PARAM_REQUEST_LIST reached the vehicle");
        let mut b = outlet_rx.rx.blocking_recv().expect("the routing thread runs");
        let f = b.frame(0);
        assert_eq!(f.name(), "PARAM_REQUEST_LIST");
        assert!(f.is_decoded(), "the consumers would decode it a second time");

        // A frame of the station's own, addressed to the vehicle, goes to it and nowhere else.
        let cmd = m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            target_system: 1,
            command: m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            ..Default::default()
        });
        let own = Arc::new(Frame::encode(254, 190, 0, cmd));
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        assert!(rt.block_on(inlet.send(Inbound { route: Route { endpoint: INTERNAL, peer: None }, frame: own })));
        let at_vehicle = take(&vehicle, 1);
        assert_eq!(at_vehicle.first().map(|g| g.0), Some(76), "COMMAND_LONG reached the vehicle");
        assert!(take(&ground, 1).is_empty(), "a frame for the vehicle is not sent to the ground station");
    }
}

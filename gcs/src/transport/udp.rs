//! UDP endpoints, driven by the routing thread ([`crate::router::plane`]).
//! A client (`udp:`, `udpout:`) talks to one fixed address; a server
//! (`udpin:`) learns its peers from what they send and forgets them after a
//! silence. Socket buffers are enlarged so that bursts are not lost in the
//! kernel.

use super::Wiring;
use crate::router::Peers;
use fc::link::framer::Decoder;
use socket2::{Domain, Protocol, Socket, Type};
use std::collections::HashMap;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

const SOCKET_BUFFER: usize = 8 << 20;

fn socket(bind: SocketAddr) -> std::io::Result<UdpSocket> {
    let s = Socket::new(Domain::for_address(bind), Type::DGRAM, Some(Protocol::UDP))?;
    // The kernel caps these at net.core.[rw]mem_max; larger is better, never fatal.
    let _ = s.set_recv_buffer_size(SOCKET_BUFFER);
    let _ = s.set_send_buffer_size(SOCKET_BUFFER);
    s.set_nonblocking(true)?;
    s.bind(&bind.into())?;
    Ok(s.into())
}

fn any_port_for(remote: SocketAddr) -> SocketAddr {
    let ip: std::net::IpAddr = if remote.ip().is_loopback() {
        if remote.is_ipv4() { [127, 0, 0, 1].into() } else { std::net::Ipv6Addr::LOCALHOST.into() }
    } else if remote.is_ipv4() {
        [0, 0, 0, 0].into()
    } else {
        std::net::Ipv6Addr::UNSPECIFIED.into()
    };
    SocketAddr::new(ip, 0)
}

/// Peers of a UDP server kept at once, each with its decoder: past this the
/// longest silent gives way to a new one.
pub const MAX_PEERS: usize = 64;

/// Valid frames after which a peer is established: a newcomer cannot take
/// its place while it keeps talking, and it keeps the full peer timeout.
const ESTABLISHED_FRAMES: u64 = 3;
/// A peer not yet established is forgotten after this silence (a spoofed
/// address sends once): the station is back to normal within it.
const PROBATION: Duration = Duration::from_millis(1500);

/// A peer of a UDP server: its frame decoder, its valid frames and when it
/// last sent one.
struct Peer {
    decoder: Decoder,
    frames: u64,
    seen: Instant,
}

impl Peer {
    fn expired(&self, now: Instant, timeout: Duration) -> bool {
        let silent = now.duration_since(self.seen);
        silent >= timeout || (self.frames < ESTABLISHED_FRAMES && silent >= PROBATION)
    }
}

enum Kind {
    Client { remote: SocketAddr, decoder: Box<Decoder> },
    Server { peers: HashMap<SocketAddr, Peer>, live: Vec<SocketAddr>, timeout: Duration },
}

/// A UDP socket and what it knows of the other side.
pub struct UdpEndpoint {
    pub sock: UdpSocket,
    kind: Kind,
}

impl std::fmt::Debug for UdpEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("UdpEndpoint");
        d.field("local", &self.sock.local_addr().ok());
        match &self.kind {
            Kind::Client { remote, .. } => d.field("remote", remote),
            Kind::Server { live, .. } => d.field("peers", live),
        };
        d.finish()
    }
}

impl UdpEndpoint {
    /// A client of one address.
    pub fn client(remote: SocketAddr) -> std::io::Result<Self> {
        Ok(Self { sock: socket(any_port_for(remote))?, kind: Kind::Client { remote, decoder: Box::default() } })
    }

    /// A server that learns its peers: an address becomes a peer with its
    /// first datagram that holds a valid frame (junk from a spoofed address
    /// teaches it nothing), at most [`MAX_PEERS`] at once, forgotten after
    /// `timeout` without a valid frame ([`PROBATION`] before it has sent
    /// [`ESTABLISHED_FRAMES`]). Past the cap a newcomer takes the place of
    /// the peer with the fewest frames among those not established or
    /// silent for [`PROBATION`], or is refused: a flood of new addresses
    /// displaces only itself, never a client that keeps talking.
    pub fn server(bind: SocketAddr, timeout: Duration) -> std::io::Result<Self> {
        let kind = Kind::Server { peers: HashMap::new(), live: Vec::new(), timeout };
        Ok(Self { sock: socket(bind)?, kind })
    }

    /// The peer a datagram from `from` counts as: itself on a server, none
    /// on a client (its one address).
    pub fn peer_of(&self, from: SocketAddr) -> Option<SocketAddr> {
        matches!(self.kind, Kind::Server { .. }).then_some(from)
    }

    /// Decode a datagram from `from`; every frame that passes goes to `on_frame`.
    pub fn receive(
        &mut self,
        w: &Wiring,
        from: SocketAddr,
        bytes: &[u8],
        now: Instant,
        mut on_frame: impl FnMut(fc::link::framer::Frame<'_>),
    ) {
        match &mut self.kind {
            // Only the vehicle's replies count; strays are ignored.
            Kind::Client { remote, decoder } => {
                if from == *remote {
                    w.decode(decoder, None, bytes, on_frame);
                }
            }
            Kind::Server { peers, live, .. } => {
                if let Some(peer) = peers.get_mut(&from) {
                    let frames = w.decode(&mut peer.decoder, Some(from), bytes, &mut on_frame) as u64;
                    if frames > 0 {
                        peer.frames += frames;
                        peer.seen = now;
                    }
                    return;
                }
                let mut peer = Peer { decoder: Decoder::default(), frames: 0, seen: now };
                peer.frames = w.decode(&mut peer.decoder, Some(from), bytes, on_frame) as u64;
                if peer.frames == 0 {
                    w.stats.ignored_datagrams.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                if peers.len() >= MAX_PEERS {
                    let victim = peers
                        .iter()
                        .filter(|(_, p)| p.frames < ESTABLISHED_FRAMES || now.duration_since(p.seen) >= PROBATION)
                        .min_by_key(|(_, p)| (p.frames, p.seen))
                        .map(|(a, _)| *a);
                    let Some(victim) = victim else {
                        w.stats.peers_refused.fetch_add(1, Ordering::Relaxed);
                        return;
                    };
                    peers.remove(&victim);
                    w.stats.peers_evicted.fetch_add(1, Ordering::Relaxed);
                }
                peers.insert(from, peer);
                *live = peers.keys().copied().collect();
                w.stats.peers.store(peers.len() as u64, Ordering::Relaxed);
            }
        }
    }

    /// Forget silent peers.
    pub fn sweep(&mut self, w: &Wiring, now: Instant) {
        if let Kind::Server { peers, live, timeout } = &mut self.kind {
            let before = peers.len();
            peers.retain(|_, p| !p.expired(now, *timeout));
            if peers.len() != before {
                *live = peers.keys().copied().collect();
                w.stats.peers.store(peers.len() as u64, Ordering::Relaxed);
            }
        }
    }

    /// Every address a frame for `peers` goes to.
    pub fn targets(&self, peers: &Peers, mut to: impl FnMut(SocketAddr)) {
        match &self.kind {
            Kind::Client { remote, .. } => to(*remote),
            Kind::Server { live, .. } => live.iter().filter(|a| peers.includes(a)).for_each(|a| to(*a)),
        }
    }
}

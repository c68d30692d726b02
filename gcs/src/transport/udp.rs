//! UDP endpoints. A client (`udp:`, `udpout:`) talks to one fixed address; a
//! server (`udpin:`) learns its peers from what they send and forgets them
//! after a silence. Socket buffers are enlarged so that bursts are not lost
//! in the kernel.

use super::Wiring;
use crate::router::Outbound;
use fc::link::framer::Decoder;
use socket2::{Domain, Protocol, Socket, Type};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

const SOCKET_BUFFER: usize = 8 << 20;

fn socket(bind: SocketAddr) -> std::io::Result<UdpSocket> {
    let s = Socket::new(Domain::for_address(bind), Type::DGRAM, Some(Protocol::UDP))?;
    // The kernel caps these at net.core.[rw]mem_max; larger is better, never fatal.
    let _ = s.set_recv_buffer_size(SOCKET_BUFFER);
    let _ = s.set_send_buffer_size(SOCKET_BUFFER);
    s.set_nonblocking(true)?;
    s.bind(&bind.into())?;
    UdpSocket::from_std(s.into())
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

/// A client of one address.
pub fn spawn_client(remote: SocketAddr, w: Wiring, mut rx: mpsc::Receiver<Outbound>) -> std::io::Result<()> {
    let sock = Arc::new(socket(any_port_for(remote))?);
    w.stats.connected.store(true, Ordering::Relaxed);
    let (rs, ws) = (sock.clone(), sock);
    let wr = w.clone();
    tokio::spawn(async move {
        let mut buf = vec![0u8; 65536];
        let mut dec = Decoder::default();
        loop {
            match rs.recv_from(&mut buf).await {
                // Only the vehicle's replies count; strays are ignored.
                Ok((n, from)) if from == remote => {
                    wr.ingest(&mut dec, None, &buf[..n]).await;
                }
                Ok(_) => {}
                // ICMP "port unreachable" while the vehicle restarts: keep going.
                Err(_) => tokio::time::sleep(std::time::Duration::from_millis(10)).await,
            }
        }
    });
    tokio::spawn(async move {
        let mut batch = Vec::with_capacity(256);
        while rx.recv_many(&mut batch, 256).await > 0 {
            for out in batch.drain(..) {
                if ws.send_to(&out.frame.raw, remote).await.is_ok() {
                    w.sent(out.frame.raw.len());
                }
            }
        }
    });
    Ok(())
}

/// Peers of a UDP server kept at once, each with its decoder: past this the
/// longest silent gives way to a new one.
pub const MAX_PEERS: usize = 64;

/// Valid frames after which a peer is established: a newcomer cannot take
/// its place while it keeps talking, and it keeps the full peer timeout.
const ESTABLISHED_FRAMES: u64 = 3;
/// A peer not yet established is forgotten after this silence (a spoofed
/// address sends once): the station is back to normal within it.
const PROBATION: std::time::Duration = std::time::Duration::from_millis(1500);

/// A peer of a UDP server: its frame decoder, its valid frames and when it
/// last sent one.
struct Peer {
    decoder: Decoder,
    frames: u64,
    seen: Instant,
}

impl Peer {
    fn expired(&self, now: Instant, timeout: std::time::Duration) -> bool {
        let silent = now.duration_since(self.seen);
        silent >= timeout || (self.frames < ESTABLISHED_FRAMES && silent >= PROBATION)
    }
}

/// A server that learns its peers: an address becomes a peer with its
/// first datagram that holds a valid frame (junk from a spoofed address
/// teaches it nothing), at most [`MAX_PEERS`] at once, forgotten after
/// `peer_timeout` without a valid frame ([`PROBATION`] before it has sent
/// [`ESTABLISHED_FRAMES`]). Past the cap a newcomer takes the place of the
/// peer with the fewest frames among those not established or silent for
/// [`PROBATION`], or is refused: a flood of new addresses displaces only
/// itself, never a client that keeps talking.
pub fn spawn_server(bind: SocketAddr, w: Wiring, mut rx: mpsc::Receiver<Outbound>) -> std::io::Result<()> {
    let sock = Arc::new(socket(bind)?);
    w.stats.connected.store(true, Ordering::Relaxed);
    // The live peers' addresses, for the sending side.
    let live: Arc<std::sync::Mutex<Vec<SocketAddr>>> = Default::default();
    let (rs, ws) = (sock.clone(), sock);
    let (rl, wl) = (live.clone(), live);
    let wr = w.clone();
    let timeout = w.peer_timeout;
    tokio::spawn(async move {
        let mut buf = vec![0u8; 65536];
        let mut peers: HashMap<SocketAddr, Peer> = HashMap::new();
        // Silent peers are forgotten on a timer, whether or not anything arrives.
        let mut sweep = tokio::time::interval(std::time::Duration::from_millis(250));
        loop {
            let got = tokio::select! {
                r = rs.recv_from(&mut buf) => Some(r),
                _ = sweep.tick() => None,
            };
            let now = Instant::now();
            let Some(got) = got else {
                let before = peers.len();
                peers.retain(|_, p| !p.expired(now, timeout));
                if peers.len() != before {
                    *rl.lock().expect("peer list") = peers.keys().copied().collect();
                    wr.stats.peers.store(peers.len() as u64, Ordering::Relaxed);
                }
                continue;
            };
            match got {
                Ok((n, from)) => {
                    let mut changed = false;
                    if let Some(peer) = peers.get_mut(&from) {
                        let frames = wr.ingest(&mut peer.decoder, Some(from), &buf[..n]).await as u64;
                        if frames > 0 {
                            peer.frames += frames;
                            peer.seen = now;
                        }
                    } else {
                        let mut peer = Peer { decoder: Decoder::default(), frames: 0, seen: now };
                        peer.frames = wr.ingest(&mut peer.decoder, Some(from), &buf[..n]).await as u64;
                        if peer.frames == 0 {
                            wr.stats.ignored_datagrams.fetch_add(1, Ordering::Relaxed);
                        } else if peers.len() < MAX_PEERS {
                            peers.insert(from, peer);
                            changed = true;
                        } else {
                            let victim = peers
                                .iter()
                                .filter(|(_, p)| {
                                    p.frames < ESTABLISHED_FRAMES || now.duration_since(p.seen) >= PROBATION
                                })
                                .min_by_key(|(_, p)| (p.frames, p.seen))
                                .map(|(a, _)| *a);
                            match victim {
                                Some(a) => {
                                    peers.remove(&a);
                                    peers.insert(from, peer);
                                    wr.stats.peers_evicted.fetch_add(1, Ordering::Relaxed);
                                    changed = true;
                                }
                                None => {
                                    wr.stats.peers_refused.fetch_add(1, Ordering::Relaxed);
                                }
                            }
                        }
                    }
                    if changed {
                        *rl.lock().expect("peer list") = peers.keys().copied().collect();
                        wr.stats.peers.store(peers.len() as u64, Ordering::Relaxed);
                    }
                }
                Err(_) => tokio::time::sleep(std::time::Duration::from_millis(10)).await,
            }
        }
    });
    tokio::spawn(async move {
        let mut batch = Vec::with_capacity(256);
        while rx.recv_many(&mut batch, 256).await > 0 {
            // The live peers once per burst, not per frame.
            let live: Vec<SocketAddr> = wl.lock().expect("peer list").clone();
            for out in batch.drain(..) {
                for a in live.iter().filter(|a| out.peers.includes(a)) {
                    if ws.send_to(&out.frame.raw, *a).await.is_ok() {
                        w.sent(out.frame.raw.len());
                    }
                }
            }
        }
    });
    Ok(())
}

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
                Ok((n, from)) if from == remote => wr.ingest(&mut dec, None, &buf[..n]).await,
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

/// A server that learns its peers.
pub fn spawn_server(bind: SocketAddr, w: Wiring, mut rx: mpsc::Receiver<Outbound>) -> std::io::Result<()> {
    let sock = Arc::new(socket(bind)?);
    w.stats.connected.store(true, Ordering::Relaxed);
    let peers: Arc<std::sync::Mutex<HashMap<SocketAddr, Instant>>> = Default::default();
    let (rs, ws) = (sock.clone(), sock);
    let (rp, wp) = (peers.clone(), peers);
    let wr = w.clone();
    tokio::spawn(async move {
        let mut buf = vec![0u8; 65536];
        // One decoder per peer: interleaved datagrams must not mix.
        let mut decoders: HashMap<SocketAddr, Decoder> = HashMap::new();
        loop {
            match rs.recv_from(&mut buf).await {
                Ok((n, from)) => {
                    rp.lock().expect("peer table").insert(from, Instant::now());
                    let dec = decoders.entry(from).or_default();
                    wr.ingest(dec, Some(from), &buf[..n]).await;
                }
                Err(_) => tokio::time::sleep(std::time::Duration::from_millis(10)).await,
            }
        }
    });
    let timeout = w.peer_timeout;
    tokio::spawn(async move {
        let mut batch = Vec::with_capacity(256);
        while rx.recv_many(&mut batch, 256).await > 0 {
            // The live peers once per burst, not per frame.
            let live: Vec<SocketAddr> = {
                let mut p = wp.lock().expect("peer table");
                p.retain(|_, seen| seen.elapsed() < timeout);
                p.keys().copied().collect()
            };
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

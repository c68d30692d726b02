//! TCP client endpoint: connects, and reconnects after a drop.

use super::Wiring;
use crate::router::Outbound;
use fc::link::framer::Decoder;
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::mpsc;

pub async fn run(addr: SocketAddr, w: Wiring, mut rx: mpsc::Receiver<Outbound>) {
    loop {
        let Ok(stream) = TcpStream::connect(addr).await else {
            // Frames for a link that is down are dropped, not queued.
            while rx.try_recv().is_ok() {}
            tokio::time::sleep(Duration::from_millis(500)).await;
            continue;
        };
        let _ = stream.set_nodelay(true);
        w.stats.connected.store(true, Ordering::Relaxed);
        let (mut r, mut wr) = stream.into_split();
        let mut dec = Decoder::default();
        let mut buf = vec![0u8; 16384];
        loop {
            tokio::select! {
                n = r.read(&mut buf) => match n {
                    Ok(0) | Err(_) => break,
                    Ok(n) => {
                        w.ingest(&mut dec, None, &buf[..n]).await;
                    }
                },
                out = rx.recv() => match out {
                    None => return,
                    Some(out) => {
                        if wr.write_all(&out.frame.raw).await.is_err() {
                            break;
                        }
                        w.sent(out.frame.raw.len());
                    }
                },
            }
        }
        w.stats.connected.store(false, Ordering::Relaxed);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

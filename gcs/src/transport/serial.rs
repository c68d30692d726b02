//! Serial endpoint (the Due's USB port, or a pty in tests). The port is
//! polled on a blocking thread; when the device disappears it is reopened
//! every 0.5 s until it comes back.

use super::Wiring;
use crate::router::Outbound;
use fc::link::framer::Decoder;
use std::io::{Read, Write};
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::sync::mpsc;

pub fn spawn(path: String, baud: u32, w: Wiring, mut rx: mpsc::Receiver<Outbound>) {
    let handle = tokio::runtime::Handle::current();
    std::thread::Builder::new()
        .name(format!("serial {path}"))
        .spawn(move || {
            let mut buf = vec![0u8; 4096];
            loop {
                let port = serialport::new(&path, baud).timeout(Duration::from_millis(5)).open();
                let mut port = match port {
                    Ok(p) => p,
                    Err(_) => {
                        while rx.try_recv().is_ok() {}
                        std::thread::sleep(Duration::from_millis(500));
                        continue;
                    }
                };
                w.stats.connected.store(true, Ordering::Relaxed);
                eprintln!("gcs: serial {path} open at {baud} baud");
                let mut dec = Decoder::default();
                'open: loop {
                    match port.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => {
                            handle.block_on(w.ingest(&mut dec, None, &buf[..n]));
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                        Err(_) => break 'open,
                    }
                    loop {
                        match rx.try_recv() {
                            Ok(out) => {
                                if port.write_all(&out.frame.raw).is_err() {
                                    break 'open;
                                }
                                w.sent(out.frame.raw.len());
                            }
                            Err(mpsc::error::TryRecvError::Empty) => break,
                            Err(mpsc::error::TryRecvError::Disconnected) => return,
                        }
                    }
                    // A pty whose other side closed reads nothing forever: check it still exists.
                    if !std::path::Path::new(&path).exists() {
                        break 'open;
                    }
                }
                w.stats.connected.store(false, Ordering::Relaxed);
                eprintln!("gcs: serial {path} lost; reopening");
            }
        })
        .expect("spawn serial thread");
}

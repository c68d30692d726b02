//! The session's raw traffic as a `.tlog` (what MAVProxy and QGroundControl
//! write): each record is the 8-byte big-endian Unix time in microseconds
//! followed by the frame as it was on the wire, but for signed frames, which
//! are logged without their signature. Files rotate by size.

use crate::frame::Frame;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::UNIX_EPOCH;
use tokio::sync::mpsc;

/// One tlog record.
pub fn record(f: &Frame, out: &mut Vec<u8>) {
    let us = f.received.duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    out.extend_from_slice(&us.to_be_bytes());
    out.extend_from_slice(&crate::signing::unsigned_copy(&f.raw));
}

/// Write the frames of `rx` under `dir`, starting a new file past `rotate_bytes`.
pub fn spawn(dir: PathBuf, stem: String, rotate_bytes: u64, mut rx: mpsc::UnboundedReceiver<Arc<Frame>>) {
    std::thread::Builder::new()
        .name("tlog".into())
        .spawn(move || {
            let mut part = 0u32;
            let mut written = 0u64;
            let mut file: Option<std::io::BufWriter<std::fs::File>> = None;
            let mut failing = false;
            let mut buf = Vec::with_capacity(512);
            let mut last_flush = std::time::Instant::now();
            while let Some(f) = rx.blocking_recv() {
                if file.is_none() || written >= rotate_bytes {
                    if let Some(mut old) = file.take() {
                        let _ = old.flush();
                        part += 1;
                    }
                    let name = if part == 0 { format!("{stem}.tlog") } else { format!("{stem}-{part}.tlog") };
                    match std::fs::create_dir_all(&dir).and_then(|_| std::fs::File::create(dir.join(&name))) {
                        Ok(fh) => {
                            file = Some(std::io::BufWriter::new(fh));
                            written = 0;
                            failing = false;
                        }
                        Err(e) => {
                            if !failing {
                                eprintln!("gcs: cannot write telemetry log {name}: {e}");
                                failing = true;
                            }
                            continue;
                        }
                    }
                }
                buf.clear();
                record(&f, &mut buf);
                let Some(fh) = file.as_mut() else { continue };
                if let Err(e) = fh.write_all(&buf) {
                    // A full disk loses log records, never the link: try a new file later.
                    if !failing {
                        eprintln!("gcs: telemetry log write failed: {e}");
                        failing = true;
                    }
                    file = None;
                    continue;
                }
                written += buf.len() as u64;
                // Flushed a few times a second, not per frame: at high rates a
                // write per frame would cost a system call each.
                if rx.is_empty() && last_flush.elapsed() > std::time::Duration::from_millis(200) {
                    let _ = fh.flush();
                    last_flush = std::time::Instant::now();
                }
            }
            if let Some(mut fh) = file {
                let _ = fh.flush();
            }
        })
        .expect("spawn tlog thread");
}

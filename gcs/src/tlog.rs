//! The session's raw traffic as a `.tlog` (what MAVProxy and QGroundControl
//! write): each record is the 8-byte big-endian Unix time in microseconds
//! followed by the frame as it was on the wire, but for signed frames, which
//! are logged without their signature. Files rotate by size.
//!
//! A part is only ever created new, never opened again: after a write error
//! (a full disk) the part keeps the whole records it has (a record cut by
//! the error is taken off its end), and the log goes on in the next free
//! part name once one can be written, with the records that waited. Records
//! are written out every 200 ms and synced to the disk every second, at
//! rotation and at shutdown, whether or not frames keep coming.

use crate::frame::Frame;

use std::collections::VecDeque;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, UNIX_EPOCH};
use tokio::sync::{mpsc, oneshot};

/// One tlog record.
pub fn record(f: &Frame, out: &mut Vec<u8>) {
    let us = f.received.duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    out.extend_from_slice(&us.to_be_bytes());
    out.extend_from_slice(&crate::signing::unsigned_copy(&f.raw));
}

/// Waiting records are written out this often, or once this many bytes wait:
/// a write per frame would cost a system call each at high rates.
const WRITE_EVERY: Duration = Duration::from_millis(200);
/// The queue is drained on a timer, not woken for each frame (a thread
/// wake-up per frame cost more than writing it); 50 ms holds 1,500 frames
/// at 30 k msg/s, well inside the tap's capacity.
const DRAIN_EVERY: Duration = Duration::from_millis(50);
const WRITE_AT: usize = 64 * 1024;
/// What is written is synced to the disk at least this often.
const SYNC_EVERY: Duration = Duration::from_secs(1);
/// After a write error, a new part is tried this often.
const RETRY_EVERY: Duration = Duration::from_secs(1);
/// Records kept while no part can be written [bytes]; past this, new
/// records are lost (counted).
const PENDING_MAX: usize = 8 << 20;

/// The name of part `k` of a session.
pub fn part_name(stem: &str, k: u32) -> String {
    if k == 0 { format!("{stem}.tlog") } else { format!("{stem}-{k}.tlog") }
}

/// What the API shows of the session log.
#[derive(Debug, Default)]
pub struct TlogStatus {
    file: Mutex<Option<String>>,
    last_error: Mutex<Option<String>>,
    write_errors: AtomicU64,
    records_written: AtomicU64,
    records_pending: AtomicU64,
    records_lost: AtomicU64,
}

impl TlogStatus {
    pub fn write_errors(&self) -> u64 {
        self.write_errors.load(Ordering::Relaxed)
    }

    pub fn last_error(&self) -> Option<String> {
        self.last_error.lock().expect("tlog status").clone()
    }

    /// The part being written (none while none can be).
    pub fn file(&self) -> Option<String> {
        self.file.lock().expect("tlog status").clone()
    }

    /// Records written, waiting to be, and lost.
    pub fn records(&self) -> TlogRecords {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        TlogRecords {
            written: g(&self.records_written),
            pending: g(&self.records_pending),
            lost: g(&self.records_lost),
        }
    }
}

/// Counts of the session log's records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TlogRecords {
    pub written: u64,
    pub pending: u64,
    pub lost: u64,
}

/// A part file as the writer uses it (a trait, so that tests can fill the disk).
trait Part: Send {
    fn write(&mut self, data: &[u8]) -> io::Result<usize>;
    fn truncate(&mut self, len: u64) -> io::Result<()>;
    fn sync(&mut self) -> io::Result<()>;
}

impl Part for std::fs::File {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        Write::write(self, data)
    }
    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)
    }
    fn sync(&mut self) -> io::Result<()> {
        self.sync_data()
    }
}

type Opener = Box<dyn FnMut(&Path) -> io::Result<Box<dyn Part>> + Send>;

fn create_new(path: &Path) -> io::Result<Box<dyn Part>> {
    Ok(Box::new(std::fs::OpenOptions::new().write(true).create_new(true).open(path)?))
}

struct Open {
    part: Box<dyn Part>,
    name: String,
    len: u64,
    unsynced: bool,
}

struct Writer {
    dir: PathBuf,
    stem: String,
    rotate_bytes: u64,
    open: Opener,
    /// The first part number that may be free.
    next_part: u32,
    file: Option<Open>,
    /// Whole records not yet written, and their lengths.
    buf: Vec<u8>,
    lens: VecDeque<usize>,
    pending_max: usize,
    last_sync: Instant,
    /// After an error: no new part before then.
    retry_at: Option<Instant>,
    /// In a run of errors (said once, and once when it ends).
    failing: bool,
    status: Arc<TlogStatus>,
}

impl Writer {
    fn new(dir: PathBuf, stem: String, rotate_bytes: u64, open: Opener, status: Arc<TlogStatus>) -> Self {
        Self {
            dir,
            stem,
            rotate_bytes,
            open,
            next_part: 0,
            file: None,
            buf: Vec::with_capacity(WRITE_AT * 2),
            lens: VecDeque::new(),
            pending_max: PENDING_MAX,
            last_sync: Instant::now(),
            retry_at: None,
            failing: false,
            status,
        }
    }

    fn push(&mut self, f: &Frame, now: Instant) {
        if self.buf.len() >= self.pending_max {
            self.status.records_lost.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let before = self.buf.len();
        record(f, &mut self.buf);
        self.lens.push_back(self.buf.len() - before);
        if self.buf.len() >= WRITE_AT {
            self.write_out(now);
        }
        self.status.records_pending.store(self.lens.len() as u64, Ordering::Relaxed);
    }

    /// Write the waiting records, rotating and starting parts as needed.
    fn write_out(&mut self, now: Instant) {
        while !self.lens.is_empty() {
            if self.file.is_none() && !self.start_part(now) {
                break;
            }
            let f = self.file.as_mut().expect("a part is open");
            // The records that fit in this part; an empty part takes one at least.
            let room = self.rotate_bytes.saturating_sub(f.len);
            let (mut take, mut bytes) = (0, 0usize);
            for &l in &self.lens {
                if (bytes + l) as u64 > room && !(take == 0 && f.len == 0) {
                    break;
                }
                bytes += l;
                take += 1;
            }
            if take == 0 {
                self.end_part();
                continue;
            }
            let mut done = 0;
            let error = loop {
                if done == bytes {
                    break None;
                }
                match f.part.write(&self.buf[done..bytes]) {
                    Ok(0) => break Some(io::Error::new(io::ErrorKind::WriteZero, "the file took no more bytes")),
                    Ok(n) => done += n,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(e) => break Some(e),
                }
            };
            let (mut whole, mut records) = (0, 0);
            for &l in &self.lens {
                if whole + l > done {
                    break;
                }
                whole += l;
                records += 1;
            }
            let mut error = error.map(|e| format!("{}: {e}", f.name));
            if whole < done
                && let Err(e) = f.part.truncate(f.len + whole as u64)
            {
                error = Some(format!("{}: cannot take a cut record off its end: {e}", f.name));
            }
            f.len += whole as u64;
            f.unsynced |= whole > 0;
            self.buf.drain(..whole);
            self.lens.drain(..records);
            self.status.records_written.fetch_add(records as u64, Ordering::Relaxed);
            if let Some(e) = error {
                self.fail(e, now);
                break;
            }
            if self.failing {
                self.failing = false;
                eprintln!("gcs: telemetry log goes on in {}", self.file.as_ref().map_or("", |f| f.name.as_str()));
            }
        }
        self.status.records_pending.store(self.lens.len() as u64, Ordering::Relaxed);
    }

    /// Create the next free part; false while none can be (or may be tried yet).
    fn start_part(&mut self, now: Instant) -> bool {
        if self.retry_at.is_some_and(|t| now < t) {
            return false;
        }
        if let Err(e) = std::fs::create_dir_all(&self.dir) {
            self.fail(format!("cannot make {}: {e}", self.dir.display()), now);
            return false;
        }
        loop {
            let name = part_name(&self.stem, self.next_part);
            match (self.open)(&self.dir.join(&name)) {
                Ok(part) => {
                    *self.status.file.lock().expect("tlog status") = Some(name.clone());
                    self.file = Some(Open { part, name, len: 0, unsynced: false });
                    self.retry_at = None;
                    return true;
                }
                // Another session's, or one this session could not remove: never reopened.
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => self.next_part += 1,
                Err(e) => {
                    self.fail(format!("cannot create {name}: {e}"), now);
                    return false;
                }
            }
        }
    }

    /// Close the part for good: synced, and the next one gets the next number.
    fn end_part(&mut self) {
        if let Some(mut f) = self.file.take() {
            if f.unsynced
                && let Err(e) = f.part.sync()
            {
                self.note_error(format!("{}: {e}", f.name));
            }
            self.next_part += 1;
            *self.status.file.lock().expect("tlog status") = None;
        }
    }

    fn note_error(&mut self, e: String) {
        self.status.write_errors.fetch_add(1, Ordering::Relaxed);
        if !self.failing {
            eprintln!("gcs: telemetry log write failed: {e}; the log goes on in a new part");
            self.failing = true;
        }
        *self.status.last_error.lock().expect("tlog status") = Some(e);
    }

    fn fail(&mut self, e: String, now: Instant) {
        self.note_error(e);
        if let Some(f) = self.file.take() {
            drop(f.part);
            // A part of ours with nothing in it goes, and its name is free again.
            if f.len > 0 || std::fs::remove_file(self.dir.join(&f.name)).is_err() {
                self.next_part += 1;
            }
            *self.status.file.lock().expect("tlog status") = None;
        }
        self.retry_at = Some(now + RETRY_EVERY);
    }

    fn sync(&mut self, now: Instant) {
        self.last_sync = now;
        if let Some(f) = self.file.as_mut().filter(|f| f.unsynced) {
            f.unsynced = false;
            if let Err(e) = f.part.sync() {
                let e = format!("{}: {e}", f.name);
                self.fail(e, now);
            }
        }
    }

    fn tick(&mut self, now: Instant) {
        self.write_out(now);
        if now.duration_since(self.last_sync) >= SYNC_EVERY {
            self.sync(now);
        }
    }

    /// At shutdown: one more try, whatever the retry time, and synced.
    fn close(&mut self, now: Instant) {
        self.retry_at = None;
        self.write_out(now);
        self.sync(now);
        let lost = self.lens.len();
        if lost > 0 {
            self.status.records_lost.fetch_add(lost as u64, Ordering::Relaxed);
            eprintln!("gcs: {lost} telemetry log records could not be written");
        }
    }

    async fn run(&mut self, mut rx: mpsc::Receiver<Arc<Frame>>, mut stop: oneshot::Receiver<()>) {
        let mut tick = tokio::time::interval(WRITE_EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut drain = tokio::time::interval(DRAIN_EVERY);
        drain.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = &mut stop => break,
                _ = drain.tick() => {
                    let now = Instant::now();
                    loop {
                        match rx.try_recv() {
                            Ok(f) => self.push(&f, now),
                            Err(mpsc::error::TryRecvError::Empty) => break,
                            Err(mpsc::error::TryRecvError::Disconnected) => {
                                self.close(Instant::now());
                                return;
                            }
                        }
                    }
                }
                _ = tick.tick() => self.tick(Instant::now()),
            }
        }
        while let Ok(f) = rx.try_recv() {
            self.push(&f, Instant::now());
        }
        self.close(Instant::now());
    }
}

/// The session log's writer, on a thread of its own (file writes block).
#[derive(Debug)]
pub struct Tlog {
    status: Arc<TlogStatus>,
    stop: Option<oneshot::Sender<()>>,
    done: std::sync::mpsc::Receiver<()>,
}

impl Tlog {
    pub fn status(&self) -> Arc<TlogStatus> {
        self.status.clone()
    }

    /// Write what has come, sync it and stop; waits at most `timeout`.
    pub fn close(mut self, timeout: Duration) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        let _ = self.done.recv_timeout(timeout);
    }
}

/// Write the frames of `rx` under `dir` as parts `stem.tlog`, `stem-1.tlog`,
/// ..., each at most `rotate_bytes` (but for a single larger record).
pub fn spawn(dir: PathBuf, stem: String, rotate_bytes: u64, rx: mpsc::Receiver<Arc<Frame>>) -> io::Result<Tlog> {
    let status = Arc::new(TlogStatus::default());
    let mut writer = Writer::new(dir, stem, rotate_bytes, Box::new(create_new), status.clone());
    let (stop_tx, stop_rx) = oneshot::channel();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    // Its own clock: the writes go out on time even with no frame coming.
    let rt = tokio::runtime::Builder::new_current_thread().enable_time().build()?;
    std::thread::Builder::new().name("tlog".into()).spawn(move || {
        rt.block_on(writer.run(rx, stop_rx));
        let _ = done_tx.send(());
    })?;
    Ok(Tlog { status, stop: Some(stop_tx), done: done_rx })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common as m;
    use std::sync::atomic::AtomicUsize;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vetor-tlog-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A frame carrying `k`; its record is [`REC`] bytes (MAVLink 2 drops
    /// the trailing zeros of a payload: the name stays empty, the value is -1).
    fn frame(k: u32) -> Frame {
        let msg = m::MavMessage::NAMED_VALUE_INT(m::NAMED_VALUE_INT_DATA {
            time_boot_ms: k,
            value: -1,
            ..Default::default()
        });
        Frame::encode(1, 1, k as u8, msg)
    }
    const REC: usize = 8 + 12 + 8;

    /// The NAMED_VALUE_INT values of a part, which must hold whole records only.
    fn values(path: &Path) -> Vec<u32> {
        let data = std::fs::read(path).unwrap();
        let (mut i, mut out) = (0, Vec::new());
        while i < data.len() {
            assert!(i + 10 <= data.len() && data[i + 8] == 0xFD, "{}: no record at byte {i}", path.display());
            let n = 12 + data[i + 9] as usize;
            assert_eq!(8 + n, REC, "{}: the record at byte {i} is not one of the test's", path.display());
            assert!(i + 8 + n <= data.len(), "{}: the record at byte {i} is cut", path.display());
            let payload = &data[i + 8 + 10..i + 8 + 10 + data[i + 9] as usize];
            out.push(u32::from_le_bytes(payload[..4].try_into().unwrap()));
            i += 8 + n;
        }
        out
    }

    /// A disk that takes `budget` more bytes, then answers ENOSPC (a write
    /// across the limit is cut short, as a real one is).
    struct Disk(Arc<AtomicUsize>);

    struct Limited {
        file: std::fs::File,
        budget: Arc<AtomicUsize>,
    }

    impl Part for Limited {
        fn write(&mut self, data: &[u8]) -> io::Result<usize> {
            let left = self.budget.load(Ordering::Relaxed);
            if left == 0 {
                return Err(io::Error::from_raw_os_error(28));
            }
            let n = Write::write(&mut self.file, &data[..data.len().min(left)])?;
            self.budget.fetch_sub(n, Ordering::Relaxed);
            Ok(n)
        }
        fn truncate(&mut self, len: u64) -> io::Result<()> {
            self.file.set_len(len)
        }
        fn sync(&mut self) -> io::Result<()> {
            self.file.sync_data()
        }
    }

    impl Disk {
        fn writer(&self, dir: &Path, rotate: u64) -> (Writer, Arc<TlogStatus>) {
            let budget = self.0.clone();
            let open: Opener = Box::new(move |p: &Path| {
                let file = std::fs::OpenOptions::new().write(true).create_new(true).open(p)?;
                Ok(Box::new(Limited { file, budget: budget.clone() }) as Box<dyn Part>)
            });
            let status = Arc::new(TlogStatus::default());
            (Writer::new(dir.to_path_buf(), "s".into(), rotate, open, status.clone()), status)
        }
    }

    #[test]
    fn a_full_disk_keeps_every_whole_record_written_and_the_log_goes_on_in_a_new_part() {
        let dir = temp_dir("full");
        // Another session's part of the same name is never opened.
        std::fs::write(dir.join("s.tlog"), b"theirs").unwrap();
        let disk = Disk(Arc::new(AtomicUsize::new(1000)));
        let (mut w, status) = disk.writer(&dir, 1 << 20);
        let t = Instant::now();
        for k in 0..100 {
            w.push(&frame(k), t);
        }
        w.write_out(t);
        assert_eq!(std::fs::read(dir.join("s.tlog")).unwrap(), b"theirs");
        let first = values(&dir.join("s-1.tlog"));
        let first_len = first.len();
        // 1000 bytes of room: 35 whole records, and the start of the 36th taken off again.
        assert_eq!(first_len, 1000 / REC, "records in the first part");
        assert_eq!(status.write_errors(), 1);
        assert!(status.last_error().unwrap().contains("s-1.tlog"), "{:?}", status.last_error());
        assert_eq!(status.file(), None);
        // Still full a second later: a new part is tried, nothing is written, and it goes again.
        w.tick(t + RETRY_EVERY);
        assert!(!dir.join("s-2.tlog").exists());
        assert_eq!(status.write_errors(), 2);
        // Room again: the records that waited come first, in order, then the new ones.
        disk.0.store(1 << 20, Ordering::Relaxed);
        w.tick(t + RETRY_EVERY / 2 * 3);
        assert!(!dir.join("s-2.tlog").exists(), "retried before its time");
        w.push(&frame(100), t + RETRY_EVERY * 2);
        w.tick(t + RETRY_EVERY * 2);
        let second = values(&dir.join("s-2.tlog"));
        assert_eq!([first, second].concat(), (0..=100).collect::<Vec<_>>(), "a record lost or repeated");
        assert_eq!(status.file().as_deref(), Some("s-2.tlog"));
        assert_eq!(status.records().written, 101);
        assert_eq!(status.records().lost, 0);
        assert_eq!(std::fs::read(dir.join("s-1.tlog")).unwrap().len(), first_len * REC);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn records_past_the_pending_cap_are_counted_lost_while_no_part_can_be_written() {
        let dir = temp_dir("cap");
        let disk = Disk(Arc::new(AtomicUsize::new(0)));
        let (mut w, status) = disk.writer(&dir, 1 << 20);
        w.pending_max = REC * 10;
        let t = Instant::now();
        for k in 0..15 {
            w.push(&frame(k), t);
        }
        w.write_out(t);
        assert_eq!(status.records().lost, 5);
        assert_eq!(status.records().pending, 10);
        assert!(std::fs::read_dir(&dir).unwrap().next().is_none(), "an empty part was left behind");
        disk.0.store(1 << 20, Ordering::Relaxed);
        w.close(t);
        assert_eq!(values(&dir.join("s.tlog")), (0..10).collect::<Vec<_>>());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn parts_rotate_at_the_size_each_whole() {
        let dir = temp_dir("rotate");
        let disk = Disk(Arc::new(AtomicUsize::new(usize::MAX)));
        let (mut w, _) = disk.writer(&dir, (REC * 3 + 20) as u64);
        let t = Instant::now();
        for k in 0..10 {
            w.push(&frame(k), t);
        }
        w.close(t);
        let parts: Vec<Vec<u32>> = (0..4).map(|k| values(&dir.join(part_name("s", k)))).collect();
        assert_eq!(parts, [vec![0, 1, 2], vec![3, 4, 5], vec![6, 7, 8], vec![9]]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn frames_reach_the_file_within_a_second_with_none_after_them_and_all_at_close() {
        let dir = temp_dir("timer");
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        let (tx, rx) = mpsc::channel(64);
        let tlog = rt.block_on(async { spawn(dir.clone(), "s".into(), 1 << 20, rx) }).unwrap();
        for k in 0..10 {
            tx.try_send(Arc::new(frame(k))).unwrap();
        }
        std::thread::sleep(Duration::from_millis(700));
        assert_eq!(values(&dir.join("s.tlog")), (0..10).collect::<Vec<_>>(), "not written out on the timer");
        for k in 10..20 {
            tx.try_send(Arc::new(frame(k))).unwrap();
        }
        tlog.close(Duration::from_secs(3));
        assert_eq!(values(&dir.join("s.tlog")), (0..20).collect::<Vec<_>>(), "not written out at close");
        std::fs::remove_dir_all(&dir).ok();
    }
}

//! The MAVLink FTP service, read-only: the vehicle's component metadata
//! ([`common::metadata`]) as files at the root of its tree, for
//! QGroundControl, MAVSDK, pymavlink's `mavftp` and MAVProxy's `ftp`.
//!
//! Every reply goes to its requester with the request's sequence number
//! plus one, its session byte and offset echoed. Sessions are the
//! client's numbers (MAVProxy routes replies by them), at most
//! [`SESSIONS`] at once, an idle one reclaimed after [`SESSION_IDLE_US`].
//! A burst streams the file from its offset, one packet per pacing
//! interval, and ends with NAK EOF at the file's size (what every client
//! waits for); reads for gaps are served during it. A request repeated
//! with the same sequence number (its reply was lost) gets the same reply.
//! Writes are refused as FileProtected.

use common::metadata::{GENERAL_FILE, PARAMETERS_FILE, crc32};

/// The files served, with their bytes in flash.
pub const FILES: [(&str, &[u8]); 2] = [
    (GENERAL_FILE, include_bytes!("../../metadata/general.json")),
    (PARAMETERS_FILE, include_bytes!("../../metadata/parameters.json.xz")),
];
/// Their CRCs (CalcFileCRC32, COMPONENT_METADATA), computed at build time.
pub const FILE_CRCS: [u32; 2] = [crc32(FILES[0].1), crc32(FILES[1].1)];

/// The most data bytes in one message.
pub const DATA_MAX: usize = 239;
/// Sessions open at once.
pub const SESSIONS: usize = 2;
/// An idle session may be taken over after this long.
pub const SESSION_IDLE_US: u64 = 10_000_000;
/// Path bytes kept from a request (every file here has a shorter name).
pub const PATH_MAX: usize = 32;

pub mod op {
    pub const NONE: u8 = 0;
    pub const TERMINATE_SESSION: u8 = 1;
    pub const RESET_SESSIONS: u8 = 2;
    pub const LIST_DIRECTORY: u8 = 3;
    pub const OPEN_FILE_RO: u8 = 4;
    pub const READ_FILE: u8 = 5;
    /// CreateFile through Rename: the writing operations.
    pub const WRITES: core::ops::RangeInclusive<u8> = 6..=13;
    pub const CALC_FILE_CRC32: u8 = 14;
    pub const BURST_READ_FILE: u8 = 15;
    pub const ACK: u8 = 128;
    pub const NAK: u8 = 129;
}

/// NAK error codes, as the specification numbers them.
pub mod err {
    pub const FAIL: u8 = 1;
    pub const INVALID_DATA_SIZE: u8 = 3;
    pub const INVALID_SESSION: u8 = 4;
    pub const NO_SESSIONS_AVAILABLE: u8 = 5;
    pub const EOF: u8 = 6;
    pub const UNKNOWN_COMMAND: u8 = 7;
    pub const FILE_PROTECTED: u8 = 9;
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// A FILE_TRANSFER_PROTOCOL request's payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Request {
    pub seq: u16,
    pub session: u8,
    pub opcode: u8,
    pub size: u8,
    pub offset: u32,
    /// The first [`PATH_MAX`] data bytes (a path, for the operations that take one).
    pub path: [u8; PATH_MAX],
}

impl Request {
    /// The path the data holds: up to `size` bytes, up to a NUL, without a
    /// leading '/'; `None` if longer than any name here.
    fn path(&self) -> Option<&[u8]> {
        let n = self.size as usize;
        if n > PATH_MAX {
            return None;
        }
        let p = &self.path[..n];
        let p = p.iter().position(|b| *b == 0).map_or(p, |i| &p[..i]);
        Some(p.strip_prefix(b"/").unwrap_or(p))
    }
}

/// What a reply's data is, filled in when it is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Body {
    Empty,
    Nak(u8),
    U32(u32),
    /// `len` bytes of file `file` from the reply's offset.
    File {
        file: u8,
        len: u8,
    },
    /// The root's entries from index `start`, as many as fit.
    Listing {
        start: u8,
    },
}

/// One reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reply {
    pub to: (u8, u8),
    pub seq: u16,
    pub session: u8,
    pub req_opcode: u8,
    pub burst_complete: bool,
    pub offset: u32,
    pub body: Body,
}

impl Reply {
    pub fn opcode(&self) -> u8 {
        if matches!(self.body, Body::Nak(_)) { op::NAK } else { op::ACK }
    }

    /// Write the data into `out` (at least [`DATA_MAX`] bytes); its size.
    pub fn data(&self, out: &mut [u8]) -> usize {
        match self.body {
            Body::Empty => 0,
            Body::Nak(code) => {
                out[0] = code;
                1
            }
            Body::U32(v) => {
                out[..4].copy_from_slice(&v.to_le_bytes());
                4
            }
            Body::File { file, len } => {
                let bytes = FILES[file as usize].1;
                // Never past the end, whatever the reply says.
                let from = (self.offset as usize).min(bytes.len());
                let n = (len as usize).min(bytes.len() - from);
                out[..n].copy_from_slice(&bytes[from..from + n]);
                n
            }
            Body::Listing { start } => listing(start as usize, out).0,
        }
    }
}

/// The root's entries from `start` ("F<name>\t<size>\0" each) packed into
/// `out`: the bytes used and the entries written.
fn listing(start: usize, out: &mut [u8]) -> (usize, usize) {
    let mut n = 0;
    let mut entries = 0;
    for (name, bytes) in FILES.iter().skip(start) {
        let mut size = [0u8; 10];
        let digits = decimal(bytes.len() as u32, &mut size);
        let len = 1 + name.len() + 1 + digits.len() + 1;
        if n + len > DATA_MAX.min(out.len()) {
            break;
        }
        out[n] = b'F';
        out[n + 1..n + 1 + name.len()].copy_from_slice(name.as_bytes());
        let mut at = n + 1 + name.len();
        out[at] = b'\t';
        out[at + 1..at + 1 + digits.len()].copy_from_slice(digits);
        at += 1 + digits.len();
        out[at] = 0;
        n = at + 1;
        entries += 1;
    }
    (n, entries)
}

fn decimal(mut v: u32, buf: &mut [u8; 10]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            return &buf[i..];
        }
    }
}

fn file_named(path: &[u8]) -> Option<usize> {
    FILES.iter().position(|(name, _)| name.as_bytes() == path)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Session {
    owner: (u8, u8),
    id: u8,
    file: u8,
    last_us: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Burst {
    owner: (u8, u8),
    session: u8,
    file: u8,
    offset: u32,
    chunk: u8,
    /// The sequence number of the next packet.
    seq: u16,
    next_us: u64,
}

/// The service's state.
#[derive(Clone, Debug, Default)]
pub struct Ftp {
    sessions: [Option<Session>; SESSIONS],
    burst: Option<Burst>,
    /// The last reply to a request, for that request repeated.
    last: Option<(Request, Reply)>,
}

impl Ftp {
    /// Answer `req` from `from` (system, component).
    pub fn request(&mut self, now_us: u64, from: (u8, u8), req: &Request) -> Option<Reply> {
        if req.opcode >= op::ACK {
            return None;
        }
        if let Some((r, reply)) = &self.last
            && r == req
            && reply.to == from
            && req.opcode != op::BURST_READ_FILE
        {
            return Some(*reply);
        }
        let reply = self.answer(now_us, from, req);
        self.last = Some((*req, reply));
        Some(reply)
    }

    fn answer(&mut self, now_us: u64, from: (u8, u8), req: &Request) -> Reply {
        let reply = |body| Reply {
            to: from,
            seq: req.seq.wrapping_add(1),
            session: req.session,
            req_opcode: req.opcode,
            burst_complete: false,
            offset: req.offset,
            body,
        };
        let nak = |code| reply(Body::Nak(code));
        if req.size as usize > DATA_MAX {
            return nak(err::INVALID_DATA_SIZE);
        }
        match req.opcode {
            op::NONE => reply(Body::Empty),
            op::RESET_SESSIONS => {
                self.sessions = [None; SESSIONS];
                self.burst = None;
                reply(Body::Empty)
            }
            op::TERMINATE_SESSION => match self.find(from, req.session) {
                Some(i) => {
                    self.sessions[i] = None;
                    if self.burst.is_some_and(|b| b.owner == from && b.session == req.session) {
                        self.burst = None;
                    }
                    reply(Body::Empty)
                }
                None => nak(err::INVALID_SESSION),
            },
            op::LIST_DIRECTORY => match req.path() {
                Some(b"") | Some(b".") => {
                    let start = req.offset as usize;
                    if start >= FILES.len() { nak(err::EOF) } else { reply(Body::Listing { start: start as u8 }) }
                }
                _ => nak(err::FILE_NOT_FOUND),
            },
            op::OPEN_FILE_RO => {
                let Some(file) = req.path().and_then(file_named) else { return nak(err::FILE_NOT_FOUND) };
                let open = Session { owner: from, id: req.session, file: file as u8, last_us: now_us };
                // The same session again (a retry with a new sequence
                // number), else a free slot, else one idle too long.
                let slot = self
                    .find(from, req.session)
                    .or_else(|| self.sessions.iter().position(Option::is_none))
                    .or_else(|| {
                        self.sessions
                            .iter()
                            .position(|s| s.is_some_and(|s| now_us.saturating_sub(s.last_us) > SESSION_IDLE_US))
                    });
                match slot {
                    Some(i) => {
                        self.sessions[i] = Some(open);
                        reply(Body::U32(FILES[file].1.len() as u32))
                    }
                    None => nak(err::NO_SESSIONS_AVAILABLE),
                }
            }
            op::READ_FILE | op::BURST_READ_FILE => {
                let Some(i) = self.find(from, req.session) else { return nak(err::INVALID_SESSION) };
                let s = self.sessions[i].as_mut().expect("found");
                s.last_us = now_us;
                let file = s.file;
                let len = FILES[file as usize].1.len() as u32;
                if req.offset >= len {
                    if req.opcode == op::BURST_READ_FILE {
                        self.burst = None;
                    }
                    return nak(err::EOF);
                }
                let want = if req.size == 0 && req.opcode == op::BURST_READ_FILE { DATA_MAX as u8 } else { req.size };
                let n = (want as u32).min(len - req.offset) as u8;
                let mut r = reply(Body::File { file, len: n });
                if req.opcode == op::BURST_READ_FILE {
                    let next = req.offset + n as u32;
                    r.burst_complete = next >= len;
                    self.burst = Some(Burst {
                        owner: from,
                        session: req.session,
                        file,
                        offset: next,
                        chunk: want,
                        seq: r.seq.wrapping_add(1),
                        next_us: now_us,
                    });
                }
                r
            }
            op::CALC_FILE_CRC32 => match req.path().and_then(file_named) {
                Some(file) => reply(Body::U32(FILE_CRCS[file])),
                None => nak(err::FILE_NOT_FOUND),
            },
            o if op::WRITES.contains(&o) => nak(err::FILE_PROTECTED),
            _ => nak(err::UNKNOWN_COMMAND),
        }
    }

    fn find(&self, owner: (u8, u8), id: u8) -> Option<usize> {
        self.sessions.iter().position(|s| s.is_some_and(|s| s.owner == owner && s.id == id))
    }

    /// The burst's next packet, if one is due (one per `interval_us`): the
    /// file's next chunk, and after the last one NAK EOF at its size.
    pub fn pump(&mut self, now_us: u64, interval_us: u64) -> Option<Reply> {
        let b = self.burst.as_mut()?;
        if now_us < b.next_us {
            return None;
        }
        b.next_us = now_us + interval_us;
        let len = FILES[b.file as usize].1.len() as u32;
        let mut r = Reply {
            to: b.owner,
            seq: b.seq,
            session: b.session,
            req_opcode: op::BURST_READ_FILE,
            burst_complete: false,
            offset: b.offset,
            body: Body::Nak(err::EOF),
        };
        b.seq = b.seq.wrapping_add(1);
        if b.offset >= len {
            self.burst = None;
            return Some(r);
        }
        let n = (b.chunk as u32).min(len - b.offset);
        r.body = Body::File { file: b.file, len: n as u8 };
        b.offset += n;
        r.burst_complete = b.offset >= len;
        let (owner, session) = (b.owner, b.session);
        if let Some(i) = self.find(owner, session) {
            self.sessions[i].as_mut().expect("found").last_us = now_us;
        }
        Some(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ME: (u8, u8) = (255, 190);

    fn req(seq: u16, session: u8, opcode: u8, offset: u32, path: &str, size: u8) -> Request {
        let mut p = [0u8; PATH_MAX];
        p[..path.len()].copy_from_slice(path.as_bytes());
        let size = if path.is_empty() { size } else { path.len() as u8 };
        Request { seq, session, opcode, size, offset, path: p }
    }

    fn data(r: &Reply) -> Vec<u8> {
        let mut out = [0u8; DATA_MAX];
        let n = r.data(&mut out);
        out[..n].to_vec()
    }

    #[test]
    fn a_file_is_listed_opened_read_in_a_burst_to_eof_and_closed() {
        let mut ftp = Ftp::default();
        let list = ftp.request(0, ME, &req(10, 0, op::LIST_DIRECTORY, 0, "/", 0)).unwrap();
        assert_eq!((list.seq, list.opcode()), (11, op::ACK));
        let text = String::from_utf8(data(&list)).unwrap();
        assert!(text.starts_with("Fgeneral.json\t") && text.contains("\0Fparameters.json.xz\t"), "{text:?}");
        assert_eq!(ftp.request(0, ME, &req(12, 0, op::LIST_DIRECTORY, 2, "/", 0)).unwrap().body, Body::Nak(err::EOF));
        let open = ftp.request(0, ME, &req(13, 7, op::OPEN_FILE_RO, 0, "/parameters.json.xz", 0)).unwrap();
        let len = FILES[1].1.len();
        assert_eq!((open.session, data(&open)), (7, (len as u32).to_le_bytes().to_vec()));
        // A burst of 100-byte chunks, then EOF at the size.
        let first = ftp.request(0, ME, &req(14, 7, op::BURST_READ_FILE, 0, "", 100)).unwrap();
        let mut got = data(&first);
        let mut seq = first.seq;
        let mut t = 0;
        loop {
            t += 10_000;
            let Some(r) = ftp.pump(t, 10_000) else { continue };
            assert_eq!(r.seq, seq.wrapping_add(1), "one more per packet");
            seq = r.seq;
            if r.body == Body::Nak(err::EOF) {
                assert_eq!(r.offset as usize, len);
                break;
            }
            assert_eq!(r.offset as usize, got.len());
            got.extend(data(&r));
        }
        assert_eq!(got, FILES[1].1);
        assert_eq!(ftp.pump(t + 10_000, 10_000), None, "the burst is over");
        // A read for a gap, exactly the size asked.
        let gap = ftp.request(t, ME, &req(40, 7, op::READ_FILE, 5, "", 50)).unwrap();
        assert_eq!((gap.offset, data(&gap)), (5, FILES[1].1[5..55].to_vec()));
        let past = ftp.request(t, ME, &req(41, 7, op::READ_FILE, len as u32, "", 50)).unwrap();
        assert_eq!(past.body, Body::Nak(err::EOF));
        let crc = ftp.request(t, ME, &req(42, 0, op::CALC_FILE_CRC32, 0, "/general.json", 0)).unwrap();
        assert_eq!(data(&crc), crc32(FILES[0].1).to_le_bytes());
        assert_eq!(ftp.request(t, ME, &req(43, 7, op::TERMINATE_SESSION, 0, "", 0)).unwrap().body, Body::Empty);
        let closed = ftp.request(t, ME, &req(44, 7, op::READ_FILE, 0, "", 50)).unwrap();
        assert_eq!(closed.body, Body::Nak(err::INVALID_SESSION));
    }

    #[test]
    fn sessions_are_bounded_retries_get_the_same_reply_and_writes_are_refused() {
        let mut ftp = Ftp::default();
        let other = (250, 0);
        assert_eq!(ftp.request(0, ME, &req(1, 1, op::OPEN_FILE_RO, 0, "general.json", 0)).unwrap().opcode(), op::ACK);
        assert_eq!(
            ftp.request(0, other, &req(1, 1, op::OPEN_FILE_RO, 0, "general.json", 0)).unwrap().opcode(),
            op::ACK
        );
        let third = ftp.request(1, other, &req(2, 2, op::OPEN_FILE_RO, 0, "general.json", 0)).unwrap();
        assert_eq!(third.body, Body::Nak(err::NO_SESSIONS_AVAILABLE));
        // Idle past the limit, a session gives way.
        let later = ftp.request(SESSION_IDLE_US + 10, other, &req(3, 2, op::OPEN_FILE_RO, 0, "general.json", 0));
        assert_eq!(later.unwrap().opcode(), op::ACK);
        // The same request again: the same reply, not a second session.
        let r = req(9, 3, op::READ_FILE, 0, "", 10);
        let a = ftp.request(0, ME, &r).unwrap();
        assert_eq!(ftp.request(0, ME, &r).unwrap(), a);
        for (opcode, code) in
            [(6, err::FILE_PROTECTED), (7, err::FILE_PROTECTED), (13, err::FILE_PROTECTED), (16, err::UNKNOWN_COMMAND)]
        {
            assert_eq!(
                ftp.request(0, ME, &req(20 + opcode as u16, 0, opcode, 0, "x", 0)).unwrap().body,
                Body::Nak(code)
            );
        }
        let missing = ftp.request(0, ME, &req(50, 4, op::OPEN_FILE_RO, 0, "/etc/passwd", 0)).unwrap();
        assert_eq!(missing.body, Body::Nak(err::FILE_NOT_FOUND));
        let mut big = req(51, 0, op::READ_FILE, 0, "", 0);
        big.size = 240;
        assert_eq!(ftp.request(0, ME, &big).unwrap().body, Body::Nak(err::INVALID_DATA_SIZE));
        assert_eq!(
            ftp.request(0, ME, &req(52, 0, op::LIST_DIRECTORY, 0, "/logs", 0)).unwrap().body,
            Body::Nak(err::FILE_NOT_FOUND)
        );
        // A reply past its file's end carries nothing rather than panicking.
        let past = Reply {
            to: ME,
            seq: 1,
            session: 0,
            req_opcode: op::READ_FILE,
            burst_complete: false,
            offset: u32::MAX,
            body: Body::File { file: 1, len: 200 },
        };
        assert!(data(&past).is_empty());
        // Answers are never answered.
        assert_eq!(ftp.request(0, ME, &req(53, 0, op::ACK, 0, "", 0)), None);
    }
}

//! Batched datagram calls for the routing thread: many datagrams per system
//! call (`recvmmsg` and `sendmmsg` on Linux), one call per datagram on other
//! systems. Nothing is allocated per call: buffers and headers are reused.

use socket2::SockAddr;
use std::io;
use std::net::{SocketAddr, UdpSocket};

/// The largest UDP payload: a datagram is never cut short.
pub const DATAGRAM_MAX: usize = 65_536;

/// Buffers for up to `capacity` datagrams received in one call.
pub struct RecvBatch {
    bufs: Vec<Box<[u8]>>,
    lens: Vec<usize>,
    from: Vec<Option<SocketAddr>>,
    count: usize,
    #[cfg(target_os = "linux")]
    sys: linux::RecvHeaders,
}

impl RecvBatch {
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        #[allow(unused_mut)]
        let mut bufs: Vec<Box<[u8]>> = (0..capacity).map(|_| vec![0u8; DATAGRAM_MAX].into_boxed_slice()).collect();
        Self {
            #[cfg(target_os = "linux")]
            sys: linux::RecvHeaders::new(&mut bufs),
            bufs,
            lens: vec![0; capacity],
            from: vec![None; capacity],
            count: 0,
        }
    }

    /// Datagrams of the last [`Self::recv`].
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Datagram `i` of the last call and its sender.
    pub fn get(&self, i: usize) -> (&[u8], Option<SocketAddr>) {
        (&self.bufs[i][..self.lens[i]], self.from[i])
    }

    /// Take the datagrams waiting on `sock` (non-blocking), as many as fit;
    /// `Ok(0)` when none is waiting.
    pub fn recv(&mut self, sock: &UdpSocket) -> io::Result<usize> {
        #[cfg(target_os = "linux")]
        let r = self.sys.recv(sock, &mut self.lens, &mut self.from);
        #[cfg(not(target_os = "linux"))]
        let r = self.recv_each(sock);
        self.count = match r {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => 0,
            Err(e) => {
                self.count = 0;
                return Err(e);
            }
        };
        Ok(self.count)
    }

    /// One `recv_from` per datagram: the portable form of [`Self::recv`].
    pub fn recv_each(&mut self, sock: &UdpSocket) -> io::Result<usize> {
        let mut n = 0;
        while n < self.bufs.len() {
            match sock.recv_from(&mut self.bufs[n]) {
                Ok((len, from)) => {
                    self.lens[n] = len;
                    self.from[n] = Some(from);
                    n += 1;
                }
                Err(e) if n > 0 && e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
        }
        Ok(n)
    }
}

impl std::fmt::Debug for RecvBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecvBatch").field("capacity", &self.bufs.len()).field("count", &self.count).finish()
    }
}

/// Datagrams queued for one socket, sent together by [`SendBatch::flush`].
#[derive(Default)]
pub struct SendBatch {
    to: Vec<SockAddr>,
    spans: Vec<(usize, usize)>,
    #[cfg(target_os = "linux")]
    sys: linux::SendHeaders,
}

impl std::fmt::Debug for SendBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SendBatch").field("queued", &self.spans.len()).finish()
    }
}

impl SendBatch {
    /// Queue `bytes[start..start + len]` of the buffer given to `flush` for `to`.
    pub fn push(&mut self, to: SocketAddr, start: usize, len: usize) {
        self.to.push(SockAddr::from(to));
        self.spans.push((start, len));
    }

    pub fn len(&self) -> usize {
        self.spans.len()
    }

    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// Send everything queued, spans taken from `bytes`; returns (datagrams
    /// sent, their bytes). What the socket refuses (its buffer full) is
    /// dropped, never waited for. The queue is empty afterwards.
    pub fn flush(&mut self, sock: &UdpSocket, bytes: &[u8]) -> (usize, usize) {
        #[cfg(target_os = "linux")]
        let sent = self.sys.send(sock, bytes, &self.to, &self.spans);
        #[cfg(not(target_os = "linux"))]
        let sent = self.send_each(sock, bytes);
        self.to.clear();
        self.spans.clear();
        sent
    }

    /// One `send_to` per datagram: the portable form of [`Self::flush`].
    pub fn send_each(&mut self, sock: &UdpSocket, bytes: &[u8]) -> (usize, usize) {
        let mut sent = (0, 0);
        for (to, &(start, len)) in self.to.iter().zip(&self.spans) {
            if let Some(to) = to.as_socket()
                && sock.send_to(&bytes[start..start + len], to).is_ok()
            {
                sent = (sent.0 + 1, sent.1 + len);
            }
        }
        self.to.clear();
        self.spans.clear();
        sent
    }
}

#[cfg(target_os = "linux")]
mod linux {
    use socket2::SockAddr;
    use std::io;
    use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV6, UdpSocket};
    use std::os::fd::AsRawFd;

    /// recvmmsg's headers, pointed once at the batch's buffers (boxed, so
    /// they never move); each call resets only what the last one changed.
    pub struct RecvHeaders {
        hdrs: Vec<libc::mmsghdr>,
        iovs: Vec<libc::iovec>,
        addrs: Vec<libc::sockaddr_storage>,
        used: usize,
    }

    impl RecvHeaders {
        pub fn new(bufs: &mut [Box<[u8]>]) -> Self {
            let n = bufs.len();
            // SAFETY: all-zero is a valid value of these C structs.
            let zero_hdr: libc::mmsghdr = unsafe { std::mem::zeroed() };
            let zero_addr: libc::sockaddr_storage = unsafe { std::mem::zeroed() };
            let mut h = Self {
                hdrs: vec![zero_hdr; n],
                iovs: bufs
                    .iter_mut()
                    .map(|b| libc::iovec { iov_base: b.as_mut_ptr().cast(), iov_len: b.len() })
                    .collect(),
                addrs: vec![zero_addr; n],
                used: n,
            };
            for i in 0..n {
                let m = &mut h.hdrs[i].msg_hdr;
                m.msg_name = (&mut h.addrs[i] as *mut libc::sockaddr_storage).cast();
                m.msg_iov = &mut h.iovs[i];
                m.msg_iovlen = 1;
            }
            h
        }

        pub fn recv(
            &mut self,
            sock: &UdpSocket,
            lens: &mut [usize],
            from: &mut [Option<SocketAddr>],
        ) -> io::Result<usize> {
            let n = self.hdrs.len();
            for h in &mut self.hdrs[..self.used.min(n)] {
                h.msg_hdr.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
                h.msg_hdr.msg_flags = 0;
                h.msg_len = 0;
            }
            // SAFETY: every header points at the batch's live buffers, of the lengths given.
            let got = unsafe {
                libc::recvmmsg(
                    sock.as_raw_fd(),
                    self.hdrs.as_mut_ptr(),
                    n as _,
                    libc::MSG_DONTWAIT as _,
                    std::ptr::null_mut(),
                )
            };
            if got < 0 {
                self.used = 0;
                return Err(io::Error::last_os_error());
            }
            let got = got as usize;
            self.used = got;
            for i in 0..got {
                lens[i] = self.hdrs[i].msg_len as usize;
                from[i] = to_socket_addr(&self.addrs[i], self.hdrs[i].msg_hdr.msg_namelen);
            }
            Ok(got)
        }
    }

    fn to_socket_addr(s: &libc::sockaddr_storage, len: libc::socklen_t) -> Option<SocketAddr> {
        match s.ss_family as libc::c_int {
            libc::AF_INET if len as usize >= std::mem::size_of::<libc::sockaddr_in>() => {
                // SAFETY: the family says this storage holds a sockaddr_in.
                let a = unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
                let ip = Ipv4Addr::from(u32::from_be(a.sin_addr.s_addr));
                Some(SocketAddr::from((ip, u16::from_be(a.sin_port))))
            }
            libc::AF_INET6 if len as usize >= std::mem::size_of::<libc::sockaddr_in6>() => {
                // SAFETY: the family says this storage holds a sockaddr_in6.
                let a = unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>() };
                let ip = Ipv6Addr::from(a.sin6_addr.s6_addr);
                let port = u16::from_be(a.sin6_port);
                Some(SocketAddr::V6(SocketAddrV6::new(ip, port, a.sin6_flowinfo, a.sin6_scope_id)))
            }
            _ => None,
        }
    }

    /// sendmmsg's headers, reused from call to call.
    #[derive(Default)]
    pub struct SendHeaders {
        hdrs: Vec<libc::mmsghdr>,
        iovs: Vec<libc::iovec>,
    }

    // SAFETY: the headers' pointers are rewritten before every call and
    // used only within it, to memory the call borrows; between calls they
    // are never read, so the headers may move to another thread.
    unsafe impl Send for SendHeaders {}

    impl SendHeaders {
        pub fn send(
            &mut self,
            sock: &UdpSocket,
            bytes: &[u8],
            to: &[SockAddr],
            spans: &[(usize, usize)],
        ) -> (usize, usize) {
            let n = spans.len();
            // SAFETY: all-zero is a valid mmsghdr.
            self.hdrs.resize(n, unsafe { std::mem::zeroed() });
            self.iovs.resize(n, libc::iovec { iov_base: std::ptr::null_mut(), iov_len: 0 });
            for i in 0..n {
                let (start, len) = spans[i];
                let data = &bytes[start..start + len];
                self.iovs[i] = libc::iovec { iov_base: data.as_ptr() as *mut _, iov_len: len };
                let h = &mut self.hdrs[i].msg_hdr;
                h.msg_name = to[i].as_ptr() as *mut _;
                h.msg_namelen = to[i].len();
                h.msg_iov = &mut self.iovs[i];
                h.msg_iovlen = 1;
                h.msg_control = std::ptr::null_mut();
                h.msg_controllen = 0;
                h.msg_flags = 0;
            }
            let (mut done, mut sent, mut sent_bytes) = (0, 0, 0);
            while done < n {
                // SAFETY: the headers point into `bytes` and `to`, alive for this call.
                let r = unsafe {
                    libc::sendmmsg(
                        sock.as_raw_fd(),
                        self.hdrs[done..].as_mut_ptr(),
                        (n - done) as _,
                        libc::MSG_DONTWAIT as _,
                    )
                };
                if r <= 0 {
                    // A full socket buffer or a refused datagram: skip the one at the front.
                    done += 1;
                    continue;
                }
                for s in &spans[done..done + r as usize] {
                    sent_bytes += s.1;
                }
                done += r as usize;
                sent += r as usize;
            }
            (sent, sent_bytes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair() -> (UdpSocket, UdpSocket) {
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        a.set_nonblocking(true).unwrap();
        b.set_nonblocking(true).unwrap();
        (a, b)
    }

    fn wait_readable(s: &UdpSocket) {
        s.set_nonblocking(false).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_secs(2))).unwrap();
        let mut probe = [0u8; 1];
        s.peek_from(&mut probe).expect("a datagram arrives");
        s.set_nonblocking(true).unwrap();
    }

    #[test]
    fn datagrams_go_out_and_come_in_whole_in_batches() {
        let (a, b) = pair();
        let to = b.local_addr().unwrap();
        let bytes: Vec<u8> = (0..=255u8).cycle().take(70_000).collect();
        let mut out = SendBatch::default();
        out.push(to, 0, 3);
        out.push(to, 3, 5);
        // The largest datagram there is arrives uncut.
        out.push(to, 100, 65_507);
        assert_eq!(out.flush(&a, &bytes), (3, 3 + 5 + 65_507));
        assert!(out.is_empty());
        wait_readable(&b);
        let mut batch = RecvBatch::new(8);
        let mut got = Vec::new();
        for _ in 0..100 {
            batch.recv(&b).unwrap();
            for i in 0..batch.len() {
                let (d, from) = batch.get(i);
                assert_eq!(from, Some(a.local_addr().unwrap()));
                got.push(d.to_vec());
            }
            if got.len() == 3 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(got, vec![bytes[0..3].to_vec(), bytes[3..8].to_vec(), bytes[100..100 + 65_507].to_vec()]);
        assert_eq!(batch.recv(&b).unwrap(), 0, "nothing waiting is no error");
    }

    #[test]
    fn the_portable_calls_do_the_same() {
        let (a, b) = pair();
        let to = b.local_addr().unwrap();
        let mut out = SendBatch::default();
        out.push(to, 1, 2);
        out.push(to, 0, 4);
        assert_eq!(out.send_each(&a, b"abcd"), (2, 6));
        wait_readable(&b);
        let mut batch = RecvBatch::new(4);
        let mut got = Vec::new();
        for _ in 0..100 {
            let n = batch.recv_each(&b).or_else(|e| if e.kind() == io::ErrorKind::WouldBlock { Ok(0) } else { Err(e) });
            for i in 0..n.unwrap() {
                got.push(batch.get(i).0.to_vec());
            }
            if got.len() == 2 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(got, vec![b"bc".to_vec(), b"abcd".to_vec()]);
    }
}

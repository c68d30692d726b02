"""Faulty links for the end-to-end tests, on loopback only: a UDP relay and
a serial (pty) relay that lose, duplicate, reorder, corrupt and delay what
passes through them, with a seeded random generator, counters of what they
did, and a log of what arrived and what was delivered (monotonic clock).

    relay = UdpRelay(("127.0.0.1", vehicle_port), Impairment.netem(), seed=1)
    relay.start()      # clients send to 127.0.0.1:relay.port
    relay.set_loss(1.0)  # the link dies (both directions)
    relay.stop()

`tc netem` would do the UDP part in a network namespace, but this machine's
kernel has no netem ("Specified qdisc kind is unknown"), so the relay does it
in user space. The semantics follow netem's where they can:

* loss: the datagram is dropped (decided first; nothing else happens to it);
* duplicate: a second copy goes through the rest independently;
* corrupt: one random bit of one random byte is flipped;
* delay: mean +- jitter, uniform; datagrams that are not reordered keep their
  order (a FIFO per direction, like netem's with a rate);
* reorder: the datagram is held back by `reorder_hold_s` beyond its delay,
  outside the FIFO, so that the ones behind it overtake it.

The serial relay joins two socat pty pairs: a client opens one end of pair A,
the vehicle one end of pair B, and the relay copies between the other two
ends, dropping, corrupting and inserting bytes at per-byte rates.

Everything runs in one background thread per relay with a bounded select
timeout; `stop()` joins it.
"""

import collections
import dataclasses
import errno
import heapq
import os
import random
import selectors
import socket
import termios
import threading
import time
import tty

UP, DOWN = "up", "down"  # client -> vehicle, vehicle -> client
DIRECTIONS = (UP, DOWN)


@dataclasses.dataclass
class Impairment:
    """What a UDP relay does to each datagram of one direction."""
    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    reorder_hold_s: float = 0.15

    @classmethod
    def netem(cls, loss=0.20, duplicate=0.05, reorder=0.10, corrupt=0.01, delay_s=0.050, jitter_s=0.020):
        """Issue 11's link: 20 % loss, 5 % duplicates, 10 % reordered, 1 %
        corrupted, 50 +- 20 ms."""
        return cls(loss, duplicate, reorder, corrupt, delay_s, jitter_s)


def _counters():
    return {"received": 0, "delivered": 0, "dropped": 0, "duplicated": 0, "reordered": 0, "corrupted": 0,
            "no_client": 0, "send_errors": 0, "bytes_in": 0, "bytes_out": 0}


def flip_random_bit(rng, data):
    b = bytearray(data)
    i = rng.randrange(len(b))
    b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


class UdpRelay:
    """A UDP relay between clients on `port` (127.0.0.1) and the vehicle at
    `vehicle_addr`. The vehicle sees the relay's own socket as its one client;
    the relay answers the client it heard from last. `impair` applies to both
    directions unless `up`/`down` are given."""

    def __init__(self, vehicle_addr, impair=None, up=None, down=None, seed=0, log_limit=200_000, port=0):
        self.vehicle_addr = vehicle_addr
        base = impair or Impairment()
        self.impair = {UP: dataclasses.replace(up or base), DOWN: dataclasses.replace(down or base)}
        self.seed = seed
        self.rng = random.Random(seed)
        self.client_sock = self._socket(port)
        self.vehicle_sock = self._socket(0)
        self.port = self.client_sock.getsockname()[1]
        self.client_addr = None
        self.counters = {d: _counters() for d in DIRECTIONS}
        # (monotonic time, direction, datagram) of everything that arrived / was sent on.
        self.arrivals = collections.deque(maxlen=log_limit)
        self.deliveries = collections.deque(maxlen=log_limit)
        self._lock = threading.Lock()
        self._heap = []  # (due, seq, direction, data)
        self._seq = 0
        self._fifo_due = {d: 0.0 for d in DIRECTIONS}
        self._drop_next = []  # (direction, predicate) one-shot filters
        self._stop = threading.Event()
        self._thread = None

    @staticmethod
    def _socket(port):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.bind(("127.0.0.1", port))
        s.setblocking(False)
        return s

    # --- control (any thread) ---------------------------------------------

    def start(self):
        self._thread = threading.Thread(target=self._run, name=f"udp-relay:{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread:
            self._thread.join(5)
            assert not self._thread.is_alive(), "the relay thread did not stop"
        self.client_sock.close()
        self.vehicle_sock.close()

    def set_loss(self, loss, direction=None):
        """Change the loss at run time (1.0: the link is dead). Datagrams
        already delayed in the relay are still delivered, as on a real link."""
        with self._lock:
            for d in ([direction] if direction else DIRECTIONS):
                self.impair[d].loss = loss

    def set_impairment(self, impair, direction=None):
        with self._lock:
            for d in ([direction] if direction else DIRECTIONS):
                self.impair[d] = dataclasses.replace(impair)

    def drop_next(self, direction, predicate):
        """Drop the next datagram of `direction` for which `predicate(data)`
        is true (once): a deterministic loss of one chosen message."""
        with self._lock:
            self._drop_next.append((direction, predicate))

    def stats(self):
        with self._lock:
            return {d: dict(c) for d, c in self.counters.items()}

    def log(self, which, direction=None, since=0.0):
        """A copy of `arrivals` or `deliveries` (optionally of one direction, after `since`)."""
        with self._lock:
            entries = list(self.arrivals if which == "arrivals" else self.deliveries)
        return [e for e in entries if (direction is None or e[1] == direction) and e[0] >= since]

    # --- the relay thread ----------------------------------------------------

    def _run(self):
        sel = selectors.DefaultSelector()
        sel.register(self.client_sock, selectors.EVENT_READ, UP)
        sel.register(self.vehicle_sock, selectors.EVENT_READ, DOWN)
        try:
            while not self._stop.is_set():
                with self._lock:
                    due = self._heap[0][0] if self._heap else None
                timeout = 0.02 if due is None else min(0.02, max(0.0, due - time.monotonic()))
                for key, _ in sel.select(timeout):
                    self._receive(key.fileobj, key.data)
                self._send_due()
        finally:
            sel.close()

    def _receive(self, sock, direction):
        for _ in range(256):  # bounded: the others get their turn
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a peer that left
                return
            now = time.monotonic()
            with self._lock:
                if direction == UP:
                    self.client_addr = addr
                elif addr != self.vehicle_addr:
                    continue
                c = self.counters[direction]
                c["received"] += 1
                c["bytes_in"] += len(data)
                self.arrivals.append((now, direction, data))
                self._impair(now, direction, data)

    def _impair(self, now, direction, data):
        imp, rng, c = self.impair[direction], self.rng, self.counters[direction]
        for i, (d, pred) in enumerate(self._drop_next):
            if d == direction and pred(data):
                del self._drop_next[i]
                c["dropped"] += 1
                return
        if rng.random() < imp.loss:
            c["dropped"] += 1
            return
        copies = 1
        if rng.random() < imp.duplicate:
            copies = 2
            c["duplicated"] += 1
        for _ in range(copies):
            out = data
            if rng.random() < imp.corrupt and out:
                out = flip_random_bit(rng, out)
                c["corrupted"] += 1
            delay = max(0.0, imp.delay_s + rng.uniform(-imp.jitter_s, imp.jitter_s))
            if rng.random() < imp.reorder:
                c["reordered"] += 1
                due = now + delay + imp.reorder_hold_s
            else:
                due = max(now + delay, self._fifo_due[direction])
                self._fifo_due[direction] = due
            self._seq += 1
            heapq.heappush(self._heap, (due, self._seq, direction, out))

    def _send_due(self):
        while True:
            with self._lock:
                if not self._heap or self._heap[0][0] > time.monotonic():
                    return
                _, _, direction, data = heapq.heappop(self._heap)
                dest = self.vehicle_addr if direction == UP else self.client_addr
                c = self.counters[direction]
                if dest is None:
                    c["no_client"] += 1
                    continue
                sock = self.vehicle_sock if direction == UP else self.client_sock
                try:
                    sock.sendto(data, dest)
                except OSError:
                    c["send_errors"] += 1
                    continue
                c["delivered"] += 1
                c["bytes_out"] += len(data)
                self.deliveries.append((time.monotonic(), direction, data))


# --- serial -------------------------------------------------------------------

@dataclasses.dataclass
class ByteImpairment:
    """What a serial relay does to the bytes of one direction (per byte)."""
    drop: float = 0.0
    corrupt: float = 0.0
    insert: float = 0.0  # a garbage byte before this one; half of them are MAVLink start bytes
    loss: float = 0.0    # whole reads dropped (1.0: the cable is cut)

    @classmethod
    def noisy(cls, drop=0.001, corrupt=0.002, insert=0.0005):
        return cls(drop, corrupt, insert)


def _open_pty(path):
    fd = os.open(str(path), os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd


class SerialRelay:
    """Copies bytes between two pty ends: `client_tty` (the far end of the
    client's socat pair) and `vehicle_tty` (the far end of the vehicle's),
    impairing them on the way. A write the pty cannot take is kept up to
    `max_pending` bytes, beyond that dropped and counted (`overflow`)."""

    def __init__(self, client_tty, vehicle_tty, impair=None, up=None, down=None, seed=0, max_pending=64 * 1024):
        base = impair or ByteImpairment()
        self.impair = {UP: dataclasses.replace(up or base), DOWN: dataclasses.replace(down or base)}
        self.seed = seed
        self.rng = random.Random(seed)
        self.paths = {UP: client_tty, DOWN: vehicle_tty}  # where each direction reads from
        self.max_pending = max_pending
        self.counters = {d: {"bytes_in": 0, "bytes_out": 0, "dropped": 0, "corrupted": 0, "inserted": 0,
                             "reads_lost": 0, "overflow": 0} for d in DIRECTIONS}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self._corrupt_next = []  # (direction, predicate) one-shot
        self.fds = {}

    def start(self):
        self.fds = {d: _open_pty(p) for d, p in self.paths.items()}
        self._thread = threading.Thread(target=self._run, name="serial-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread:
            self._thread.join(5)
            assert not self._thread.is_alive(), "the serial relay thread did not stop"
        for fd in self.fds.values():
            os.close(fd)
        self.fds = {}

    def set_loss(self, loss, direction=None):
        with self._lock:
            for d in ([direction] if direction else DIRECTIONS):
                self.impair[d].loss = loss

    def stats(self):
        with self._lock:
            return {d: dict(c) for d, c in self.counters.items()}

    def corrupt_next(self, direction, predicate):
        """Flip one bit of the next read of `direction` for which
        `predicate(data)` is true (once): a deterministic hit on a chosen
        message (a writer's frame usually comes in one read)."""
        with self._lock:
            self._corrupt_next.append((direction, predicate))

    def _mangle(self, direction, data):
        imp, rng, c = self.impair[direction], self.rng, self.counters[direction]
        for i, (d, pred) in enumerate(self._corrupt_next):
            if d == direction and pred(data):
                del self._corrupt_next[i]
                c["corrupted"] += 1
                data = flip_random_bit(rng, data)
                break
        if rng.random() < imp.loss:
            c["reads_lost"] += 1
            c["dropped"] += len(data)
            return b""
        if not (imp.drop or imp.corrupt or imp.insert):
            return data
        out = bytearray()
        for b in data:
            if imp.insert and rng.random() < imp.insert:
                out.append(rng.choice((0xFD, 0xFE)) if rng.random() < 0.5 else rng.randrange(256))
                c["inserted"] += 1
            if imp.drop and rng.random() < imp.drop:
                c["dropped"] += 1
                continue
            if imp.corrupt and rng.random() < imp.corrupt:
                b ^= 1 << rng.randrange(8)
                c["corrupted"] += 1
            out.append(b)
        return bytes(out)

    def _run(self):
        other = {UP: DOWN, DOWN: UP}
        pending = {UP: bytearray(), DOWN: bytearray()}  # bytes waiting to be written, by direction
        sel = selectors.DefaultSelector()
        for d, fd in self.fds.items():
            sel.register(fd, selectors.EVENT_READ, d)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(0.02):
                    d = key.data
                    try:
                        data = os.read(key.fd, 4096)
                    except BlockingIOError:
                        continue
                    except OSError as e:  # EIO: the other side of the pty pair is gone for now
                        if e.errno != errno.EIO:
                            raise
                        time.sleep(0.01)
                        continue
                    with self._lock:
                        self.counters[d]["bytes_in"] += len(data)
                        out = self._mangle(d, data)
                        room = self.max_pending - len(pending[d])
                        if len(out) > room:
                            self.counters[d]["overflow"] += len(out) - max(room, 0)
                            out = out[:max(room, 0)]
                        pending[d] += out
                for d in DIRECTIONS:
                    if not pending[d]:
                        continue
                    try:
                        n = os.write(self.fds[other[d]], bytes(pending[d]))
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError as e:
                        if e.errno != errno.EIO:
                            raise
                        continue
                    del pending[d][:n]
                    with self._lock:
                        self.counters[d]["bytes_out"] += n
        finally:
            sel.close()

#!/usr/bin/env python3
"""Routing benchmark of the `gcs` daemon beside mavlink-router, MAVProxy and a plain socat relay.

Run (from the repository root, after `cargo build --release -p gcs`; needs
socat, `apt-get install socat`, and the .venv of tests/python/requirements.txt,
nothing more):

    .venv/bin/python tests/bench/router_bench.py --gcs target/release/gcs \
        [--mavlink-router PATH] \
        [--rates 3000,10000,30000] [--seconds 5] [--routers gcs,gcs-udp,mavlink-router,mavproxy,socat] \
        [--wait-idle 1200 --retries 2] [--catchup-ms 2] [--json FILE] [--keep]

mavlink-router is not installed by anything of the project: build it outside
the repository with tests/bench/mavlink_router.sh (it prints the binary's path)
and pass that as --mavlink-router; with it, and no --routers, it is measured
after gcs-udp. For a figure that does not depend on the machine's load,
tests/bench/router_callgrind.py counts instructions per routed message of gcs
and mavlink-router under callgrind.

It prints two Markdown tables: one row per (router, rate, receiver) with the
achieved send rate, the share delivered, losses, duplicates, out-of-order
arrivals, p50/p99/max latency and the router's CPU in cores; and one row per
trial with what is needed to judge it (harness CPU, other load, CPU stolen by
the VM host, sender stalls, kernel drop counters, gcs's own link counters).

What is measured
----------------
The harness plays the vehicle: one sender process sends a MAVLink 2 stream of
TIMESYNC frames, one frame per UDP datagram as a vehicle link would, to the
router's vehicle port on 127.0.0.1. Each frame carries a marker in `tc1` and
a counter in `ts1` (TIMESYNC has no target, is in the common dialect that gcs
decodes, and neither gcs nor MAVProxy answers a TIMESYNC whose tc1 != 0).
The frames are encoded before the run; the sender takes
`time.monotonic_ns()` immediately before each `send()` and keeps the stamps.
Pacing follows an absolute schedule (frame i is due at t0 + i/rate): the
sender sleeps while the next frame is more than 20 us away (timer slack set to
1 us) and spins otherwise; frames that fell due while it slept go out back to
back, so it sends in small bursts. After a stall (the sender preempted, or the
VM's vCPU taken by the host) it sends at most --catchup-ms (2 ms) of backlog
back to back and moves its schedule on by the rest, as a vehicle link with a
fixed bandwidth would; the achieved rate, the largest burst, the longest gap
and the total schedule slip are reported. With --catchup-ms 1e9 the whole
backlog goes out at once, which punishes routers with small socket buffers.

Receivers run in their own processes, so the sender is not slowed by them:
  * gcs: two UDP clients, each first sends a HEARTBEAT (MAV_TYPE_GCS) to
    its `udpin:` endpoint so that the daemon learns it (and again every second,
    as a ground station does, so the 10 s peer timeout never strikes), and
    one WebSocket client on /api/v1/stream?filter=^TIMESYNC$ (a minimal
    RFC 6455 client from the standard library; every text message is JSON
    with "name" and "message"; the daemon's {"lagged": n} notes are counted).
  * gcs-udp: the same daemon with the two UDP clients and no WebSocket, to
    show what the WebSocket stream costs.
  * mavlink-router (tests/bench/mavlink_router.sh builds it): a config file
    (-c, with -d an empty directory so that nothing of /etc is read) with
    three UDP endpoints in server mode, the vehicle's port and two client
    ports, the same topology as gcs's `--link udpin:` and two `udpin:`
    endpoints; the two UDP clients send their HEARTBEATs to them as to gcs.
    Its TCP server is off (TcpServerPort = 0), and so is its logging, as by
    default; its sockets keep the kernel's default buffer sizes (it sets
    none). `mavlink-router-tlog` is the same with its telemetry log on (Log,
    LogTelemetry, LogSystemId = 1 so that it starts at the first frame; it
    writes each frame with two unbuffered write()s), to compare with gcs,
    which always writes its session tlog.
  * MAVProxy 1.8.75: `--master=udpin:VP --out=udpout:C1 --out=udpout:C2
    --daemon --non-interactive`, its default modules and its telemetry log
    (gcs writes its tlog too). The two UDP receivers are bound to C1 and C2.
    MAVProxy has no JSON WebSocket stream comparable to gcs's (its `wsserver`
    output speaks binary MAVLink over WebSocket and needs wsproto, which is
    not installed), so it has no WebSocket receiver.
  * socat: `socat -u UDP-RECV:VP,bind=127.0.0.1 UDP-SENDTO:127.0.0.1:C1`, one
    UDP receiver, kernel default buffers. It does nothing but relay, so its
    latency is what the harness itself adds on this machine: the floor that
    the routers' p50/p99 should be read against.

Every receiver timestamps each datagram with `time.monotonic_ns()` right after
`recv` returns. CLOCK_MONOTONIC is one system-wide clock on Linux, so send and
receive stamps taken in different processes are comparable. Latency is
receive stamp minus the send stamp of the same counter. Per receiver the
harness counts delivered (unique counters received / counters sent), lost,
duplicates and out-of-order arrivals (a counter below the highest seen), and
the kernel's drop counter of the receiver's own socket (/proc/net/udp), so a
loss in the harness is not blamed on the router. The drop counter of the
router's vehicle socket is reported too: that is where a router that does not
keep up, or keeps a small receive buffer, loses frames.

Before each stream the sender sends probe frames (TIMESYNC with another tc1
marker, and a vehicle HEARTBEAT, from component 2 so that gcs's per-source
sequence-gap counter of the stream is not disturbed) until every receiver has
seen one; then everything idles for one second (the router's idle CPU is
measured there), then the stream starts. After the last frame the harness
waits until no receiver got anything for one second (at most 20 s).

Router CPU is utime + stime from /proc/PID/stat of the router process and its
descendants (all threads), sampled every 20 ms; "cores" is the CPU time
between the start of the stream and the first sample after the last frame
arrived anywhere, divided by that wall time. A router that falls behind and
drains a backlog afterwards is charged for it. "harness cores" is the same
for the sender, the receivers and the harness's own main process together
(it polls every 20 ms); "other load cores" is the
rest of the machine's busy time (/proc/stat) over the trial: other processes
and kernel threads. "CPU stolen by the VM host" is /proc/stat's steal time.
CPU per frame and context switches per frame (all threads,
/proc/PID/task/*/status) are the router's totals divided by frames sent; the
per-thread split is in the --json output.

For gcs, GET /api/v1/link is read before and after the stream: the deltas of
the vehicle link's rx_frames and sequence_gaps, and each endpoint's
tx_frames and tx_dropped (frames the router could not queue for an
endpoint), are reported.

Each router is started afresh for each (rate, router) trial; trials run one
after the other, interleaved by rate, in the same invocation.

Caveats
-------
Run it on an otherwise idle machine: a build next to it shows as "other load
cores" and disturbs everything. --wait-idle waits for quiet first; a trial
during which other processes used more than 0.25 cores is marked
"(disturbed)", and with --retries run again (after waiting) keeping the least
disturbed attempt. On the project's VMs the host also takes the vCPUs away
now and then for tens of milliseconds (little of it shows as steal time, but
the sender sees gaps of 50-130 ms on an idle machine); frames in flight then
wait, so the max and often the p99 are the VM's, for every router and for
socat alike, and each such stall also costs the sender schedule (hence
achieved rates some percent below the target even at 3000 msg/s).

Everything runs on one machine over loopback: the routers, the Python sender
and three Python receivers share the same cores (2 on the project's
machines). At the higher rates the harness itself uses a good part of a core,
and its processes compete with the router; the p99 there is dominated by
scheduling of the harness, which is why socat is measured in the same run.
Loopback UDP delivers into the receiving socket inside `sendto`, so there is
no NIC, no interrupt coalescing and no wire: this measures the routers' own
cost, not a radio link. Python's `send` costs a few microseconds, which caps
the achievable rate; the achieved rate is reported beside the target. At
30000 msg/s a router that needs most of a core plus the harness (about 0.7
core) fill both cores of a 2-core machine, the sender falls behind and the
achieved rate is lower (about 25000 msg/s with the default --catchup-ms).
"""

import argparse
import ctypes
import json
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from array import array
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

STREAM_MARK = 0x5645544F52000001  # tc1 of measured frames (top byte nonzero: never trimmed)
PROBE_MARK = 0x5645544F52000002  # tc1 of readiness probes
TIMESYNC_ID = 111
SPIN_NS = 20_000  # spin instead of sleeping when the next frame is closer than this
QUIET_S = 1.0  # a stream is over when no receiver got anything for this long
DRAIN_CAP_S = 20.0
IDLE_S = 1.0
QUIET_CORES = 0.15  # other processes below this count as an idle machine
DISTURBED_CORES = 0.25  # a trial with more other load than this is marked, and retried with --retries
SOCK_BUF = 8 << 20  # receivers ask for this much (the kernel caps it at rmem_max)
CLK_TCK = os.sysconf("SC_CLK_TCK")
MAVLINK_ROUTER = "/tmp/mavlink-router-build/build/src/mavlink-routerd"  # tests/bench/mavlink_router.sh's default

mono = time.monotonic_ns


# ---------------------------------------------------------------- helpers


def stop_processes(procs):
    """Join the harness's child processes, terminating any that linger."""
    for p in procs:
        p.join(3)
        if p.is_alive():
            p.terminate()
            p.join(2)

def free_port(kind=socket.SOCK_DGRAM, taken=()):
    while True:
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", 0))
            p = s.getsockname()[1]
        if p not in taken:
            return p


def set_timer_slack(ns=1000):
    try:
        ctypes.CDLL(None, use_errno=True).prctl(29, ns, 0, 0, 0)  # PR_SET_TIMERSLACK
    except Exception:
        pass


def proc_tree(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{tid}/children") as f:
                    todo.extend(int(c) for c in f.read().split())
        except OSError:
            pass
    return out


def cpu_seconds(pids):
    """utime + stime [s] of these processes (all their threads)."""
    total = 0
    for p in pids:
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total / CLK_TCK


def machine_cpu():
    """(user + nice + system, irq + softirq, steal) CPU seconds of the whole machine (/proc/stat)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
        user, nice, system, _idle, _iowait, irq, softirq, steal = v
        return (user + nice + system) / CLK_TCK, (irq + softirq) / CLK_TCK, steal / CLK_TCK
    except (OSError, IndexError, ValueError):
        return None, None, None


def busy_processes(seconds=1.0, skip=()):
    """Processes that used more than 1 % of a core over `seconds`: [(cores, pid, name)]."""
    def snap():
        out = {}
        for d in os.listdir("/proc"):
            if d.isdigit() and int(d) not in skip:
                try:
                    with open(f"/proc/{d}/stat") as f:
                        text = f.read()
                    fields = text.rsplit(")", 1)[1].split()
                    out[int(d)] = (text[text.index("(") + 1:text.rindex(")")], int(fields[11]) + int(fields[12]))
                except (OSError, ValueError, IndexError):
                    pass
        return out
    a = snap()
    time.sleep(seconds)
    b = snap()
    busy = [((t - a[p][1]) / CLK_TCK / seconds, p, name) for p, (name, t) in b.items() if p in a]
    return sorted((x for x in busy if x[0] > 0.01), reverse=True)


def thread_cpu(pid):
    """{thread name: [CPU seconds, context switches]} of one process (threads of a name summed)."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                text = f.read()
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                # voluntary_ctxt_switches + nonvoluntary_ctxt_switches
                switches = sum(int(line.split()[1]) for line in f if "ctxt_switches:" in line)
            name = text[text.index("(") + 1:text.rindex(")")]
            fields = text.rsplit(")", 1)[1].split()
            e = out.setdefault(name, [0.0, 0])
            e[0] += (int(fields[11]) + int(fields[12])) / CLK_TCK
            e[1] += switches
        except (OSError, ValueError, IndexError):
            pass
    return out


def udp_drops(port):
    """Kernel drop counters of the IPv4 UDP sockets bound to this local port."""
    drops = 0
    try:
        with open("/proc/net/udp") as f:
            next(f)
            for line in f:
                parts = line.split()
                if int(parts[1].split(":")[1], 16) == port:
                    drops += int(parts[-1])
    except (OSError, ValueError, IndexError):
        return None
    return drops


def frame_counters(buf, n):
    """(tc1, ts1) of each TIMESYNC frame in a datagram, and the count of other frames."""
    out, other, off = [], 0, 0
    while off + 12 <= n:
        if buf[off] != 0xFD:
            other += 1
            break
        plen = buf[off + 1]
        size = 12 + plen + (13 if buf[off + 2] & 1 else 0)
        if buf[off + 7] == TIMESYNC_ID and buf[off + 8] == 0 and buf[off + 9] == 0 and plen >= 8:
            p = off + 10
            out.append((int.from_bytes(buf[p:p + 8], "little"),
                        int.from_bytes(buf[p + 8:p + min(plen, 16)], "little")))
        else:
            other += 1
        off += size
    return out, other


def heartbeat(sysid, compid, mavtype):
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    autopilot = (mavlink2.MAV_AUTOPILOT_INVALID if mavtype == mavlink2.MAV_TYPE_GCS
                 else mavlink2.MAV_AUTOPILOT_GENERIC)
    return mavlink2.MAVLink_heartbeat_message(mavtype, autopilot, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3).pack(mav)


def encode_stream(n):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for i in range(n):
        mav.seq = i & 0xFF
        frames.append(bytes(mavlink2.MAVLink_timesync_message(STREAM_MARK, i).pack(mav)))
    return frames


# ---------------------------------------------------------------- processes

def sender_main(frames, n, rate, catchup_ns, port, probing, go, abort, stop, conn):
    """Probe until `probing` is cleared, wait for `go`, send n frames at `rate`, report, and
    stay (so that the parent can read its CPU time) until `stop`."""
    set_timer_slack()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCK_BUF)
    s.connect(("127.0.0.1", port))
    probe_mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=2)
    hb = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC,
                                            0, 0, mavlink2.MAV_STATE_ACTIVE, 3)
    k = 0
    while probing.is_set():
        for msg in (hb, mavlink2.MAVLink_timesync_message(PROBE_MARK, k)):
            probe_mav.seq = k & 0xFF
            k += 1
            try:
                s.send(msg.pack(probe_mav))
            except OSError:  # ICMP port unreachable while the router starts
                pass
        time.sleep(0.02)
    go.wait()
    if abort.is_set():
        return
    stamps = array("q", bytes(8 * n))
    send = s.send
    errors = 0
    max_burst = burst = 0
    late_1ms = 0
    period = 1e9 / rate
    cpu0 = time.process_time()
    t0 = mono() + 2_000_000
    i = 0
    slipped = 0
    while i < n:
        now = mono()
        due = t0 + int(i * period)
        if due <= now:
            if now - due > catchup_ns:
                # Stalled (preempted, or the VM's vCPU was taken): do not dump the
                # whole backlog at once, as no vehicle link would; move the
                # schedule on instead. The achieved rate shows what was lost.
                slipped += now - due - catchup_ns
                t0 += now - due - catchup_ns
            if now - due > 1_000_000:
                late_1ms += 1
            stamps[i] = now
            try:
                send(frames[i])
            except OSError:
                errors += 1
            i += 1
            burst += 1
            continue
        if burst > max_burst:
            max_burst = burst
        burst = 0
        wait = due - now
        if wait > SPIN_NS:
            time.sleep((wait - 5_000) / 1e9)
    max_burst = max(max_burst, burst)
    cpu = time.process_time() - cpu0
    conn.send({"stamps": stamps.tobytes(), "errors": errors, "max_burst": max_burst,
               "late_1ms": late_1ms, "cpu": cpu, "probes": k, "slipped_ms": slipped / 1e6})
    conn.close()
    stop.wait(DRAIN_CAP_S + 30)


class Tally:
    def __init__(self, n):
        self.n = n
        self.recv = array("q", bytes(8 * n))
        self.dups = self.ooo = self.bogus = self.other = 0
        self.highest = -1

    def add(self, c, t):
        if c >= self.n:
            self.bogus += 1
            return
        if self.recv[c]:
            self.dups += 1
            return
        self.recv[c] = t
        if c < self.highest:
            self.ooo += 1
        else:
            self.highest = c

    def result(self, **extra):
        return {"recv": self.recv.tobytes(), "dups": self.dups, "ooo": self.ooo, "bogus": self.bogus,
                "other": self.other, **extra}


def udp_receiver_main(mode, port, n, ready, last_rx, stop, conn):
    """mode 'client': talk to a udpin endpoint at `port`; 'bind': listen on `port`."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCK_BUF)
    hb = heartbeat(255, 190, mavlink2.MAV_TYPE_GCS)
    if mode == "bind":
        s.bind(("127.0.0.1", port))
    else:
        s.bind(("127.0.0.1", 0))
        s.connect(("127.0.0.1", port))
    local_port = s.getsockname()[1]
    s.settimeout(0.1)
    tally = Tally(n)
    buf = bytearray(65536)
    next_hb = 0
    while True:
        if mode == "client":
            now = mono()
            if now >= next_hb:
                try:
                    s.send(hb)
                except OSError:
                    pass
                next_hb = now + 1_000_000_000
        try:
            got = s.recv_into(buf)
        except socket.timeout:
            if stop.is_set():
                break
            continue
        except OSError:  # ICMP port unreachable before the router listens
            time.sleep(0.01)
            continue
        t = mono()
        frames, other = frame_counters(buf, got)
        tally.other += other
        for tc1, ts1 in frames:
            if tc1 == STREAM_MARK:
                tally.add(ts1, t)
                last_rx.value = t
            elif tc1 == PROBE_MARK:
                ready.value = 1
            else:
                tally.other += 1
    drops = udp_drops(local_port)
    conn.send(tally.result(kernel_drops=drops, rcvbuf=s.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) // 2))
    conn.close()
    s.close()


def ws_send(sock, opcode, payload=b""):
    mask = os.urandom(4)
    head = bytes([0x80 | opcode])
    ln = len(payload)
    if ln < 126:
        head += bytes([0x80 | ln])
    elif ln < 65536:
        head += bytes([0x80 | 126]) + ln.to_bytes(2, "big")
    else:
        head += bytes([0x80 | 127]) + ln.to_bytes(8, "big")
    sock.sendall(head + mask + bytes(b ^ mask[i & 3] for i, b in enumerate(payload)))


def ws_receiver_main(http_port, path, n, ready, last_rx, stop, conn):
    """A minimal RFC 6455 client reading gcs's JSON message stream."""
    import base64
    tally = Tally(n)
    lagged = lag_notes = parse_errors = 0
    deadline = time.monotonic() + 30
    while True:
        try:
            s = socket.create_connection(("127.0.0.1", http_port), timeout=2)
            break
        except OSError:
            if time.monotonic() > deadline:
                conn.send(tally.result(error="cannot connect", lagged=0, lag_notes=0, parse_errors=0))
                return
            time.sleep(0.05)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCK_BUF)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{http_port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    buf = bytearray()
    while b"\r\n\r\n" not in buf:
        chunk = s.recv(4096)
        if not chunk:
            break
        buf += chunk
    head, _, rest = bytes(buf).partition(b"\r\n\r\n")
    if b" 101 " not in head.split(b"\r\n", 1)[0]:
        conn.send(tally.result(error=f"no upgrade: {head[:200]!r}", lagged=0, lag_notes=0, parse_errors=0))
        return
    buf = bytearray(rest)
    s.settimeout(0.1)
    frag = bytearray()
    loads = json.loads
    sample = None
    closed = False
    while not closed:
        try:
            chunk = s.recv(1 << 18)
        except socket.timeout:
            if stop.is_set():
                break
            continue
        if not chunk:
            break
        t = mono()
        buf += chunk
        off, size = 0, len(buf)
        while size - off >= 2:
            b0, b1 = buf[off], buf[off + 1]
            ln, h = b1 & 0x7F, 2
            if ln == 126:
                if size - off < 4:
                    break
                ln, h = int.from_bytes(buf[off + 2:off + 4], "big"), 4
            elif ln == 127:
                if size - off < 10:
                    break
                ln, h = int.from_bytes(buf[off + 2:off + 10], "big"), 10
            masked = b1 & 0x80
            if masked:
                h += 4
            if size - off < h + ln:
                break
            payload = bytes(buf[off + h:off + h + ln])
            if masked:
                m = buf[off + h - 4:off + h]
                payload = bytes(b ^ m[i & 3] for i, b in enumerate(payload))
            off += h + ln
            op = b0 & 0x0F
            if op == 9:
                ws_send(s, 10, payload)
                continue
            if op == 8:
                closed = True
                break
            if op in (0, 1):
                frag += payload
                if not b0 & 0x80:
                    continue
                text, frag = bytes(frag), bytearray()
                try:
                    d = loads(text)
                except ValueError:
                    parse_errors += 1
                    continue
                if "lagged" in d and "message" not in d:
                    lagged += int(d["lagged"])
                    lag_notes += 1
                    continue
                msg = d.get("message") or {}
                if "TIMESYNC" in msg and isinstance(msg["TIMESYNC"], dict):
                    msg = msg["TIMESYNC"]
                tc1, ts1 = msg.get("tc1"), msg.get("ts1")
                if d.get("name") != "TIMESYNC" or tc1 is None or ts1 is None:
                    tally.other += 1
                    continue
                if sample is None:
                    sample = text[:300].decode(errors="replace")
                if tc1 == STREAM_MARK:
                    tally.add(ts1, t)
                    last_rx.value = t
                elif tc1 == PROBE_MARK:
                    ready.value = 1
                else:
                    tally.other += 1
        del buf[:off]
    try:
        ws_send(s, 8, (1000).to_bytes(2, "big"))
    except OSError:
        pass
    s.close()
    conn.send(tally.result(lagged=lagged, lag_notes=lag_notes, parse_errors=parse_errors, sample=sample))
    conn.close()


# ---------------------------------------------------------------- routers

def mavlink_router_conf(vehicle_port, client_ports, log_dir=None):
    """mavlink-router's configuration for the bench topology: the vehicle's port and the
    clients' ports as UDP servers on 127.0.0.1 (as gcs's `udpin:`), no TCP server, and
    no logging unless log_dir (then only its telemetry log, from the first frame on)."""
    lines = ["[General]", "TcpServerPort = 0", "ReportStats = false", "DebugLogLevel = info"]
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        # LogSystemId: start at once (otherwise it waits for a HEARTBEAT of component 1);
        # the flight-stack log stays idle (the harness's HEARTBEAT is MAV_AUTOPILOT_GENERIC).
        lines += [f"Log = {log_dir}", "LogTelemetry = true", "LogMode = always", "LogSystemId = 1"]
    for name, port in [("vehicle", vehicle_port)] + [(f"client{i + 1}", p) for i, p in enumerate(client_ports)]:
        lines += ["", f"[UdpEndpoint {name}]", "Mode = Server", "Address = 127.0.0.1", f"Port = {port}"]
    return "\n".join(lines) + "\n"


class Router:
    """One router process for one trial."""

    def __init__(self, kind, args, tmp):
        self.kind, self.args, self.tmp = kind, args, Path(tmp)
        taken = set()
        self.vp = free_port(taken=taken)
        taken.add(self.vp)
        self.c1 = free_port(taken=taken)
        taken.add(self.c1)
        self.c2 = free_port(taken=taken)
        taken.add(self.c2)
        self.hp = free_port(socket.SOCK_STREAM, taken=taken)
        self.log = open(self.tmp / f"{kind}.log", "wb")
        env = dict(os.environ)
        if kind in ("mavlink-router", "mavlink-router-tlog"):
            conf = self.tmp / "mavlink-router.conf"
            (self.tmp / "conf.d").mkdir(exist_ok=True)
            conf.write_text(mavlink_router_conf(self.vp, (self.c1, self.c2),
                                                self.tmp / "mavlink-router-logs" if kind.endswith("-tlog") else None))
            cmd = [args.mavlink_router, "-c", str(conf), "-d", str(self.tmp / "conf.d")]
            self.receivers = [("udp1", "client", self.c1), ("udp2", "client", self.c2)]
        elif kind in ("gcs", "gcs-udp"):
            cmd = [args.gcs, "--link", f"udpin:127.0.0.1:{self.vp}", "--no-default-endpoints",
                   "--endpoint", f"udpin:127.0.0.1:{self.c1}", "--endpoint", f"udpin:127.0.0.1:{self.c2}",
                   "--data-dir", str(self.tmp / "gcs-data"), "--http", f"127.0.0.1:{self.hp}"]
            # UDP clients talk to the udpin endpoints; one WebSocket.
            self.receivers = [("udp1", "client", self.c1), ("udp2", "client", self.c2)]
            if kind == "gcs":
                self.receivers.append(("ws", "ws", self.hp))
        elif kind == "mavproxy":
            cmd = [sys.executable, args.mavproxy, f"--master=udpin:127.0.0.1:{self.vp}",
                   f"--out=udpout:127.0.0.1:{self.c1}", f"--out=udpout:127.0.0.1:{self.c2}",
                   "--daemon", "--non-interactive", f"--state-basedir={self.tmp}",
                   "--logfile=mavproxy/mav.tlog"]
            env.update(HOME=str(self.tmp), PYTHONUNBUFFERED="1")
            self.receivers = [("udp1", "bind", self.c1), ("udp2", "bind", self.c2)]
        elif kind == "socat":
            cmd = [args.socat, "-u", f"UDP-RECV:{self.vp},bind=127.0.0.1", f"UDP-SENDTO:127.0.0.1:{self.c1}"]
            self.receivers = [("udp1", "bind", self.c1)]
        else:
            raise ValueError(kind)
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, cwd=self.tmp, env=env, stdin=subprocess.DEVNULL,
                                     stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self):
        return self.proc.poll() is None

    def wait_up(self, timeout):
        if not self.kind.startswith("gcs"):
            return True
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.alive():
            if self.link_stats() is not None:
                return True
            time.sleep(0.05)
        return False

    def link_stats(self):
        if not self.kind.startswith("gcs"):
            return None
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.hp}/api/v1/link", timeout=2) as r:
                return json.load(r)
        except (OSError, ValueError):
            return None

    def cpu(self):
        return cpu_seconds(proc_tree(self.proc.pid))

    def stop(self):
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT if self.kind.startswith("gcs") else signal.SIGTERM)
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
            except ProcessLookupError:
                pass
        self.log.close()

    def log_tail(self, n=15):
        try:
            return "\n".join((self.tmp / f"{self.kind}.log").read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


# ---------------------------------------------------------------- one trial

def percentile(sorted_vals, q):
    if not sorted_vals:
        return None
    k = min(len(sorted_vals) - 1, max(0, int(round(q * (len(sorted_vals) - 1)))))
    return sorted_vals[k]


def link_delta(before, after):
    if not before or not after:
        return None
    eps = {}
    for b, a in zip(before["endpoints"], after["endpoints"]):
        eps[a["name"]] = {k: a[k] - b[k] for k in ("rx_frames", "tx_frames", "tx_dropped", "sequence_gaps",
                                                   "crc_errors", "unknown_messages")}
    return {"vehicle_rx_frames": after["rx_frames"] - before["rx_frames"],
            "vehicle_sequence_gaps": after["sequence_gaps"] - before["sequence_gaps"],
            "vehicle_crc_errors": after["crc_errors"] - before["crc_errors"], "endpoints": eps}


def run_trial(ctx, kind, rate, args, frames):
    n = int(rate * args.seconds)
    tmp = tempfile.mkdtemp(prefix=f"router-bench-{kind}-{rate}-")
    res = {"router": kind, "target": rate, "sent": n, "receivers": {}, "error": None}
    router = Router(kind, args, tmp)
    res["cmd"] = " ".join(router.cmd)
    procs = []
    t_setup = time.monotonic()
    try:
        if not router.wait_up(20):
            res["error"] = f"{kind} did not come up:\n{router.log_tail()}"
            return res
        probing, go, stop, abort = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
        probing.set()
        rx = []
        for name, mode, port in router.receivers:
            ready, last_rx = ctx.RawValue("i", 0), ctx.RawValue("q", 0)
            parent, child = ctx.Pipe(duplex=False)
            if mode == "ws":
                target = ws_receiver_main
                pargs = (port, "/api/v1/stream?filter=%5ETIMESYNC%24", n, ready, last_rx, stop, child)
            else:
                target = udp_receiver_main
                pargs = (mode, port, n, ready, last_rx, stop, child)
            p = ctx.Process(target=target, args=pargs, daemon=True)
            p.start()
            procs.append(p)
            rx.append((name, p, ready, last_rx, parent))
        s_parent, s_child = ctx.Pipe(duplex=False)
        sender = ctx.Process(target=sender_main, daemon=True,
                             args=(frames, n, rate, int(args.catchup_ms * 1e6), router.vp,
                                   probing, go, abort, stop, s_child))
        sender.start()
        procs.append(sender)
        deadline = time.monotonic() + (90 if kind == "mavproxy" else 30)
        while not all(r[2].value for r in rx):
            if time.monotonic() > deadline or not router.alive():
                missing = [r[0] for r in rx if not r[2].value]
                res["error"] = f"receivers {missing} never saw a probe through {kind}:\n{router.log_tail()}"
                stop.set()
                abort.set()
                probing.clear()
                go.set()
                return res
            time.sleep(0.05)
        probing.clear()
        res["setup_s"] = time.monotonic() - t_setup
        time.sleep(0.1)
        harness_pids = [p.pid for p in procs] + [os.getpid()]
        c_idle0, t_idle0 = router.cpu(), mono()
        time.sleep(IDLE_S)
        res["idle_cores"] = (router.cpu() - c_idle0) / ((mono() - t_idle0) / 1e9)
        before = router.link_stats()
        vp_drops0 = udp_drops(router.vp)
        h0 = cpu_seconds(harness_pids)
        busy0, irq0, steal0 = machine_cpu()
        threads0 = thread_cpu(router.proc.pid)
        samples = [(mono(), router.cpu())]
        t_go = samples[0][0]
        go.set()
        sent = None
        while sent is None:
            if s_parent.poll(0.02):
                sent = s_parent.recv()
            elif not sender.is_alive() and not s_parent.poll(0):
                res["error"] = f"sender died (exit code {sender.exitcode})"
                return res
            samples.append((mono(), router.cpu()))
        t_sent = mono()
        while True:
            now = mono()
            last = max(r[3].value for r in rx)
            samples.append((now, router.cpu()))
            if now - max(last, t_sent) > QUIET_S * 1e9 or now - t_sent > DRAIN_CAP_S * 1e9:
                break
            time.sleep(0.02)
        h1 = cpu_seconds(harness_pids)
        threads1 = thread_cpu(router.proc.pid)
        res["threads"] = {k: {"cpu_s": round(v[0] - threads0.get(k, [0, 0])[0], 3),
                              "ctxt_switches": v[1] - threads0.get(k, [0, 0])[1]}
                          for k, v in threads1.items() if v[0] - threads0.get(k, [0, 0])[0] > 0}
        busy1, irq1, steal1 = machine_cpu()
        wall = (samples[-1][0] - t_go) / 1e9
        r_cpu = samples[-1][1] - samples[0][1]
        if busy0 is not None:
            res["steal_ms"] = (steal1 - steal0) * 1e3
            # Interrupt time: loopback delivery runs in softirq, mostly in the sender's context.
            res["irq_cores"] = (irq1 - irq0) / wall
            # Everything else the machine did meanwhile: other processes, the kernel's own threads.
            # Without IRQ time accounting (the usual kernel config) an interrupt's tick is charged to
            # the task it interrupted and also counted as irq/softirq here: so add them back in.
            res["other_cores"] = max(0.0, (busy1 - busy0) + (irq1 - irq0) - r_cpu - (h1 - h0)) / wall
        last = max(r[3].value for r in rx)
        end = next(((t, c) for t, c in samples if t >= max(last, t_sent)), samples[-1])
        res["router_cpu_s"] = end[1] - samples[0][1]
        res["cores"] = res["router_cpu_s"] / ((end[0] - t_go) / 1e9)
        res["window_s"] = (end[0] - t_go) / 1e9
        res["harness_cores"] = (h1 - h0) / ((samples[-1][0] - t_go) / 1e9)
        res["vehicle_socket_drops"] = None if vp_drops0 is None else udp_drops(router.vp) - vp_drops0
        res["link"] = link_delta(before, router.link_stats())
        stop.set()
        stamps = array("q")
        stamps.frombytes(sent["stamps"])
        res["achieved"] = (n - 1) / ((stamps[-1] - stamps[0]) / 1e9) if n > 1 else 0
        res["sender"] = {k: sent[k] for k in ("errors", "max_burst", "late_1ms", "cpu", "probes", "slipped_ms")}
        res["sender"]["max_gap_ms"] = max((stamps[i + 1] - stamps[i] for i in range(n - 1)), default=0) / 1e6
        for name, p, _, _, pipe in rx:
            if not pipe.poll(10):
                res["receivers"][name] = {"error": "no result"}
                continue
            r = pipe.recv()
            recv = array("q")
            recv.frombytes(r.pop("recv"))
            lat = sorted((recv[i] - stamps[i]) / 1e6 for i in range(n) if recv[i])
            got = len(lat)
            r.update(unique=got, delivered_pct=100.0 * got / n, lost=n - got,
                     p50=percentile(lat, 0.50), p99=percentile(lat, 0.99), p999=percentile(lat, 0.999),
                     max=lat[-1] if lat else None, negative=sum(1 for x in lat if x < 0))
            res["receivers"][name] = r
        return res
    finally:
        router.stop()
        stop_processes(procs)
        if args.keep:
            res["tmp"] = tmp
        else:
            shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------- report

def fmt(x, digits=2):
    return "—" if x is None else f"{x:.{digits}f}"


def delivered(r):
    pct = r["delivered_pct"]
    return "100" if r["lost"] == 0 else (f"{pct:.3f}" if pct > 99.9 else f"{pct:.2f}")


def report(results, args):
    lines = [f"Router benchmark: {args.seconds:g} s per trial, rates {','.join(map(str, args.rates))} msg/s, "
             f"{os.cpu_count()} CPUs, loopback; MAVLink 2 TIMESYNC, one frame per datagram. "
             f"gcs: {args.gcs} (modified {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(args.gcs_mtime))}"
             + (", REPLACED DURING THE RUN" if os.path.getmtime(args.gcs) != args.gcs_mtime else "") + ")"
             + (f"; mavlink-router: {args.mavlink_router}" if any(r.startswith("mavlink-router") for r in
                                                                 args.routers.split(",")) else "") + ".", "",
             f"Other processes before the start: {args.load_before[0]:.2f} cores"
             + ("" if args.load_before[0] < 0.15 else " (" + ", ".join(
                 f"{name} {c:.2f}" for c, _, name in args.load_before[1]) + "): results are disturbed")
             + ".", "",
             f"A router marked (disturbed) ran while other processes used more than {DISTURBED_CORES} cores "
             "(see \"other load cores\").", "",
             "| router | target msg/s | achieved msg/s | receiver | delivered % | lost | dup | out-of-order "
             "| p50 ms | p99 ms | max ms | router CPU cores |",
             "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        if r["error"]:
            lines.append(f"| {r['router']} | {r['target']} | — | — | failed | | | | | | | |")
            continue
        for name, x in r["receivers"].items():
            if "error" in x and "unique" not in x:
                lines.append(f"| {r['router']} | {r['target']} | {r['achieved']:.0f} | {name} | {x['error']} "
                             "| | | | | | | |")
                continue
            mark = " (disturbed)" if r.get("other_cores", 0) > DISTURBED_CORES else ""
            lines.append(f"| {r['router']}{mark} | {r['target']} | {r['achieved']:.0f} | {name} | {delivered(x)} "
                         f"| {x['lost']} | {x['dups']} | {x['ooo']} | {fmt(x['p50'], 3)} | {fmt(x['p99'], 3)} "
                         f"| {fmt(x['max'], 1)} | {fmt(r['cores'], 3)} |")
    lines += ["", "Diagnostics per trial:", "",
              "| router | target | idle cores | harness cores | other load cores | irq+softirq cores "
              "| CPU stolen by the VM host ms "
              "| sender max burst / max gap ms / schedule slipped ms | kernel drops: router vehicle socket "
              "| kernel drops: receivers | router CPU us / ctx switches per frame | gcs /api/v1/link deltas |",
              "|---|---:|---:|---:|---:|---:|---:|---|---:|---|---|---|"]
    for r in results:
        if r["error"]:
            lines.append(f"| {r['router']} | {r['target']} | error: "
                         f"{r['error'].splitlines()[0]} | | | | | | | | | |")
            continue
        rd = ", ".join(f"{k} {v.get('kernel_drops', '—')}" for k, v in r["receivers"].items() if k != "ws")
        ws = r["receivers"].get("ws")
        extra = ""
        if r.get("link"):
            L = r["link"]
            eps = "; ".join(f"{name}: tx {e['tx_frames']}, tx_dropped {e['tx_dropped']}"
                            for name, e in list(L["endpoints"].items())[1:])
            extra = f"vehicle rx {L['vehicle_rx_frames']}, seq gaps {L['vehicle_sequence_gaps']}; {eps}"
            if ws:
                extra += f"; ws lagged notes {ws.get('lag_notes')}, frames lagged {ws.get('lagged')}"
        sd = r["sender"]
        per = "—"
        if r.get("router_cpu_s") is not None:
            per = f"{r['router_cpu_s'] / r['sent'] * 1e6:.0f} us"
            if r.get("threads"):
                per += f" / {sum(t['ctxt_switches'] for t in r['threads'].values()) / r['sent']:.1f}"
        lines.append(f"| {r['router']} | {r['target']} | {fmt(r['idle_cores'], 3)} | {fmt(r['harness_cores'], 2)} "
                     f"| {fmt(r.get('other_cores'), 2)} | {fmt(r.get('irq_cores'), 2)} | {fmt(r.get('steal_ms'), 0)} "
                     f"| {sd['max_burst']} / {sd['max_gap_ms']:.1f} / "
                     f"{sd['slipped_ms']:.0f} | {r['vehicle_socket_drops']} | {rd} | {per} | {extra} |")
    errs = [r for r in results if r["error"]]
    for r in errs:
        lines += ["", f"{r['router']} at {r['target']}/s failed: {r['error']}"]
    return "\n".join(lines)


def wait_quiet(budget_s):
    """Wait up to budget_s for other processes to use < QUIET_CORES for 6 s; return (load, top 5)."""
    deadline = time.monotonic() + budget_s
    quiet = 0
    while True:
        others = busy_processes(3.0, skip={os.getpid()})
        load = sum(c for c, _, _ in others)
        quiet = quiet + 1 if load < QUIET_CORES else 0
        if quiet >= 2 or time.monotonic() >= deadline or (budget_s <= 0 and quiet):
            return load, others[:5]
        if load < QUIET_CORES:
            continue
        print(f"waiting for the machine to be idle: {load:.2f} cores busy in "
              + ", ".join(f"{name}[{pid}] {c:.2f}" for c, pid, name in others[:5]), file=sys.stderr)
        time.sleep(min(10.0, max(0.0, deadline - time.monotonic())))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--gcs", required=True, help="path of the gcs binary (target/release/gcs)")
    ap.add_argument("--rates", default="3000,10000,30000", help="comma-separated msg/s")
    ap.add_argument("--seconds", type=float, default=5.0, help="stream duration per trial")
    ap.add_argument("--routers", default=None,
                    help="comma-separated, of gcs (2 UDP clients and a WebSocket), gcs-udp (the 2 UDP "
                         "clients only), mavlink-router, mavlink-router-tlog (its telemetry log on), "
                         "mavproxy, socat; default gcs,gcs-udp,mavproxy,socat, with mavlink-router "
                         "after gcs-udp when --mavlink-router is given")
    ap.add_argument("--mavproxy", default=str(Path(sys.executable).with_name("mavproxy.py")))
    ap.add_argument("--socat", default=shutil.which("socat") or "socat")
    ap.add_argument("--mavlink-router", metavar="PATH",
                    help=f"mavlink-routerd, as built by tests/bench/mavlink_router.sh (default {MAVLINK_ROUTER})")
    ap.add_argument("--catchup-ms", type=float, default=2.0,
                    help="the sender sends at most this much of a backlog back to back after a stall (default 2 ms)")
    ap.add_argument("--wait-idle", type=float, default=0.0, metavar="SECONDS",
                    help="wait up to this long in all (before starting, and before each retry) for "
                         "other processes to go quiet (under 0.15 cores for 6 s)")
    ap.add_argument("--retries", type=int, default=0,
                    help=f"run a trial again (after --wait-idle) when other processes used more than "
                         f"{DISTURBED_CORES} cores during it, keeping the least disturbed (default 0)")
    ap.add_argument("--json", help="also write the raw results here")
    ap.add_argument("--keep", action="store_true", help="keep each trial's temporary directory (logs)")
    args = ap.parse_args()
    args.rates = [int(x) for x in args.rates.split(",") if x]
    args.gcs = str(Path(args.gcs).resolve())
    if args.routers is None:
        args.routers = ("gcs,gcs-udp,mavlink-router,mavproxy,socat" if args.mavlink_router
                        else "gcs,gcs-udp,mavproxy,socat")
    args.mavlink_router = args.mavlink_router or MAVLINK_ROUTER
    routers = [x for x in args.routers.split(",") if x]
    known = {"gcs", "gcs-udp", "mavlink-router", "mavlink-router-tlog", "mavproxy", "socat"}
    if set(routers) - known:
        ap.error(f"unknown routers {sorted(set(routers) - known)}: choose from {sorted(known)}")
    args.gcs_mtime = os.path.getmtime(args.gcs) if os.path.exists(args.gcs) else 0
    if args.seconds <= 0 or args.seconds > 60 or any(r <= 0 or r > 200_000 for r in args.rates):
        ap.error("rates must be in (0, 200000] msg/s and --seconds in (0, 60]")
    for kind, path in (("gcs", args.gcs), ("gcs-udp", args.gcs), ("mavproxy", args.mavproxy),
                       ("mavlink-router", args.mavlink_router), ("mavlink-router-tlog", args.mavlink_router),
                       ("socat", args.socat)):
        if kind in routers and not (os.access(path, os.X_OK) or (kind == "mavproxy" and os.path.exists(path))):
            ap.error(f"{kind}: {path} not found or not executable")
    wait_until = time.monotonic() + args.wait_idle  # one budget for all the waiting of the run
    args.load_before = wait_quiet(args.wait_idle)
    ctx = mp.get_context("fork")
    t = time.monotonic()
    frames = encode_stream(int(max(args.rates) * args.seconds))
    print(f"encoded {len(frames)} frames in {time.monotonic() - t:.1f} s", file=sys.stderr)
    results = []
    for rate in args.rates:
        for kind in routers:
            t = time.monotonic()
            best = None
            for attempt in range(args.retries + 1):
                if attempt:
                    print(f"{kind} @ {rate}/s: {best.get('other_cores', 0):.2f} cores of other load, "
                          f"trying again ({attempt}/{args.retries})", file=sys.stderr)
                    wait_quiet(max(0.0, wait_until - time.monotonic()))
                r = run_trial(ctx, kind, rate, args, frames)
                r["attempts"] = attempt + 1
                if best is None or (not r["error"] and (best["error"] or r.get("other_cores", 0)
                                                        < best.get("other_cores", 0))):
                    best = r
                if not r["error"] and r.get("other_cores", 0) <= DISTURBED_CORES:
                    break
            r = best
            results.append(r)
            summary = r["error"].splitlines()[0] if r["error"] else ", ".join(
                f"{k} {v.get('delivered_pct', 0):.2f}%" for k, v in r["receivers"].items())
            print(f"{kind} @ {rate}/s: {summary} ({time.monotonic() - t:.1f} s)", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    print(report(results, args))


if __name__ == "__main__":
    main()

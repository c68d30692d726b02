#!/usr/bin/env python3
"""Instructions per routed message of gcs (and mavlink-router) under callgrind.

Run (from the repository root, after `cargo build --release -p gcs --bin gcs`;
needs valgrind, `apt-get install valgrind`, and the .venv of
tests/python/requirements.txt; mavlink-router is optional, built outside the
repository by tests/bench/mavlink_router.sh):

    .venv/bin/python tests/bench/router_callgrind.py --gcs target/release/gcs \\
        [--mavlink-router /tmp/mavlink-router-build/build/src/mavlink-routerd] \\
        [--frames 20000] [--rate 500] [--repeat 1] [--top 25] [--json FILE] [--keep]

What is measured
----------------
The topology is router_bench.py's (whose sender and receivers it reuses): the
harness plays the vehicle and sends MAVLink 2 TIMESYNC frames, one per UDP
datagram, to the router's vehicle port; two UDP clients send HEARTBEATs to
the router's client ports (gcs: `--link udpin:` and two `--endpoint udpin:`,
no WebSocket; mavlink-router: three UDP server endpoints, no TCP server, no
log) and receive every frame. The router runs under
`valgrind --tool=callgrind --collect-systime=nsec`; the harness runs natively.

For each router there are two runs, each started afresh:
  * the burst: after startup, the clients' first HEARTBEATs and a settling
    pause, `callgrind_control -z` zeroes the counters, the sender sends
    --frames frames at --rate msg/s, the harness waits until both clients
    have had nothing for --quiet-s seconds, and `callgrind_control -d` dumps
    the counters: the instructions (Ir) of everything the process did in
    that window, all threads, user space only;
  * the baseline: the same, with no frames, for the same wall time: what
    the idle process costs over such a window (timers, the clients'
    HEARTBEATs, which both runs route alike).
Instructions per routed message = (Ir of the burst - Ir of the baseline,
scaled to the burst's window) / frames; "routed" means one frame in from the
vehicle and out to both clients, with whatever else the router does per
frame (gcs: its message store, telemetry log and broadcast channel too). The
same difference per function gives the tables of inclusive and self cost
per message (read from the dumps), and sysCount the system calls per message
(their kernel time is not in Ir).

The rate is modest so that the router, slowed some 50x by callgrind, keeps up
and handles about one frame per wake-up, as at a vehicle's ordinary rates:
then the count depends little on timing and is stable from run to run. The
clients' p50 latency is printed: if it grows to many ms the router fell
behind, handled frames in batches, and the count is lower than at an
ordinary rate (lower --rate), and the run is marked "(fell behind)". Frames
the router lost (kernel drops on its vehicle socket) are not counted as
routed; losses are reported and the run is marked "(losses)": run again on a
quieter machine (callgrind makes a router slow enough that another busy
process stalls it, and a stalled router drops frames: mavlink-router keeps the
kernel's default socket buffers).

Reading the tables: under valgrind clock_gettime enters the kernel (natively
it is a vDSO call that does not), so it is counted apart from the other
system calls; `syscall` in the system-call table is std's futex (a wake-up of
another thread). "By kind" groups self cost by function names (allocation,
memcpy, hashing, clocks and timers, MAVLink decoding, framing, JSON,
channels, the tokio runtime, the router's own code). TIMESYNC has target
fields in gcs's dialect (MAVLink 2 extensions), so gcs decodes each frame to
route it, as it would a COMMAND_LONG; a message without targets (ATTITUDE) is
not decoded at all.
"""

import argparse
import json
import multiprocessing as mp
import os
import re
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
import router_bench as rb  # noqa: E402  (the sender, the receivers, mavlink-router's config)

mono = time.monotonic_ns


def callgrind_totals(path):
    """{event: total} of a callgrind output file."""
    events, totals = None, None
    with open(path) as f:
        for line in f:
            if line.startswith("events:"):
                events = line.split()[1:]
            elif line.startswith("summary:") or (line.startswith("totals:") and totals is None):
                totals = [int(x) for x in line.split()[1:]]  # summary: the part's total
    return dict(zip(events or [], totals or []))


def parse_callgrind(path):
    """({function [object]: self [Ir, sysCount]}, {function [object]: inclusive [Ir, sysCount]}) of one
    callgrind output file (its name compression, position compression, and call lines, whose cost
    is the callee's inclusive cost and goes to the caller's inclusive cost only). Read here rather
    than with callgrind_annotate, which counts the frames active at a mid-run dump (a call line
    with 0 calls) as their own self cost."""
    names = {"ob": {}, "fl": {}, "fn": {}}
    kind_of = {"ob": "ob", "cob": "ob", "fl": "fl", "fi": "fl", "fe": "fl", "cfi": "fl", "cfl": "fl",
               "fn": "fn", "cfn": "fn"}
    ev = {"Ir": 0, "sysCount": None}
    self_c, incl_c = {}, {}
    ob = fn = None
    in_call = False
    def name(kind, text):
        m = re.match(r"\((\d+)\)(?:\s+(.*))?$", text)
        if not m:
            return text
        if m.group(2) is not None:
            names[kind][m.group(1)] = m.group(2)
        return names[kind].get(m.group(1), "?")
    with open(path, errors="replace") as f:
        for line in f:
            c = line[:1]
            if c.isdigit() or c in "+-*":
                parts = line.split()
                costs = parts[1:]
                ir = int(costs[0]) if costs else 0
                sc = int(costs[ev["sysCount"]]) if ev["sysCount"] is not None and len(costs) > ev["sysCount"] else 0
                key = f"{fn} [{os.path.basename(ob or '?')}]"
                e = incl_c.setdefault(key, [0, 0])
                e[0] += ir
                e[1] += sc
                if not in_call:
                    e = self_c.setdefault(key, [0, 0])
                    e[0] += ir
                    e[1] += sc
                in_call = False
                continue
            if line.startswith("events:"):
                evs = line.split()[1:]
                ev = {"Ir": evs.index("Ir"), "sysCount": evs.index("sysCount") if "sysCount" in evs else None}
                continue
            k, sep, rest = line.rstrip("\n").partition("=")
            if not sep:
                continue
            if k == "calls":
                in_call = True
            elif k in kind_of:
                v = name(kind_of[k], rest)
                if k == "ob":
                    ob = v
                elif k == "fn":
                    fn = v
    return self_c, incl_c


def router_cmd(kind, args, tmp, vp, c1, c2, hp):
    if kind == "gcs":
        return [args.gcs, "--link", f"udpin:127.0.0.1:{vp}", "--no-default-endpoints",
                "--endpoint", f"udpin:127.0.0.1:{c1}", "--endpoint", f"udpin:127.0.0.1:{c2}",
                "--data-dir", str(tmp / "gcs-data"), "--http", f"127.0.0.1:{hp}"]
    conf = tmp / "mavlink-router.conf"
    (tmp / "conf.d").mkdir(exist_ok=True)
    conf.write_text(rb.mavlink_router_conf(vp, (c1, c2)))
    return [args.mavlink_router, "-c", str(conf), "-d", str(tmp / "conf.d")]


def gcs_link(hp):
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{hp}/api/v1/link", timeout=10) as r:
            return json.load(r)
    except (OSError, ValueError):
        return None


def control(what, pid):
    r = subprocess.run(["callgrind_control", what, str(pid)], capture_output=True, text=True, timeout=120)
    if r.returncode != 0 or "OK" not in r.stdout:
        raise RuntimeError(f"callgrind_control {what} {pid}: {r.stdout.strip()} {r.stderr.strip()}")


def run_one(ctx, kind, n, window_s, args, frames):
    """One run under callgrind: n frames (or none, for window_s seconds) between a zero and a dump."""
    tmp = Path(tempfile.mkdtemp(prefix=f"router-callgrind-{kind}-{n}-"))
    taken = set()
    ports = []
    for k in (socket.SOCK_DGRAM,) * 3 + (socket.SOCK_STREAM,):
        ports.append(rb.free_port(k, taken=taken))
        taken.add(ports[-1])
    vp, c1, c2, hp = ports
    cmd = ["valgrind", "--tool=callgrind", "--collect-systime=nsec", "--dump-instr=no",
           f"--callgrind-out-file={tmp}/callgrind.out.%p"] + router_cmd(kind, args, tmp, vp, c1, c2, hp)
    res = {"router": kind, "frames": n, "cmd": " ".join(cmd), "error": None}
    log = open(tmp / "router.log", "wb")
    proc = subprocess.Popen(cmd, cwd=tmp, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    procs = []
    probing, go, stop, abort = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
    probing.set()
    try:
        rx = []
        for name, port in (("udp1", c1), ("udp2", c2)):
            ready, last_rx = ctx.RawValue("i", 0), ctx.RawValue("q", 0)
            parent, child = ctx.Pipe(duplex=False)
            p = ctx.Process(target=rb.udp_receiver_main, daemon=True,
                            args=("client", port, max(n, 1), ready, last_rx, stop, child))
            p.start()
            procs.append(p)
            rx.append((name, ready, last_rx, parent))
        s_parent, s_child = ctx.Pipe(duplex=False)
        sender = ctx.Process(target=rb.sender_main, daemon=True,
                             args=(frames, n, args.rate, int(1e12), vp, probing, go, abort, stop, s_child))
        sender.start()
        procs.append(sender)
        deadline = time.monotonic() + args.startup_s
        while not all(r[1].value for r in rx):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"receivers never saw a probe through {kind} under callgrind")
            time.sleep(0.1)
        probing.clear()
        time.sleep(args.settle_s)
        before = gcs_link(hp) if kind == "gcs" else None
        drops0 = rb.udp_drops(vp)
        control("-z", proc.pid)
        t0 = mono()
        go.set()
        if n:
            while not s_parent.poll(0.1):
                if not sender.is_alive():
                    raise RuntimeError("sender died")
            sent = s_parent.recv()
            t_sent = mono()
            while True:
                last = max(r[2].value for r in rx)
                now = mono()
                if now - max(last, t_sent) > args.quiet_s * 1e9:
                    break
                if now - t_sent > 300e9:
                    break
                time.sleep(0.05)
        else:
            sent = None
            time.sleep(max(0.0, window_s - (mono() - t0) / 1e9))
        control("-d", proc.pid)
        res["window_s"] = (mono() - t0) / 1e9
        res["vehicle_socket_drops"] = None if drops0 is None else rb.udp_drops(vp) - drops0
        after = gcs_link(hp) if kind == "gcs" else None
        if before and after:
            res["gcs_vehicle_rx_frames"] = after["rx_frames"] - before["rx_frames"]
            res["gcs_tx_dropped"] = sum(a["tx_dropped"] - b["tx_dropped"]
                                        for a, b in zip(after["endpoints"], before["endpoints"]))
        stop.set()
        res["receivers"] = {}
        stamps = array("q")
        if sent:
            stamps.frombytes(sent["stamps"])
            res["achieved"] = (n - 1) / ((stamps[-1] - stamps[0]) / 1e9) if n > 1 else 0
        for name, _, _, pipe in rx:
            if not pipe.poll(20):
                res["receivers"][name] = {"error": "no result"}
                continue
            r = pipe.recv()
            recv = array("q")
            recv.frombytes(r.pop("recv"))
            lat = sorted((recv[i] - stamps[i]) / 1e6 for i in range(n) if recv[i]) if n else []
            res["receivers"][name] = {"delivered": len(lat), "p50_ms": rb.percentile(lat, 0.5),
                                      "p99_ms": rb.percentile(lat, 0.99), "dups": r["dups"]}
        dumps = sorted(tmp.glob(f"callgrind.out.{proc.pid}.*"), key=lambda p: int(p.suffix[1:]))
        if not dumps:
            raise RuntimeError("no callgrind dump")
        res["dump"] = str(dumps[0])
        res["totals"] = callgrind_totals(dumps[0])
        self_c, incl_c = parse_callgrind(dumps[0])
        res["inclusive"] = {k: v[0] for k, v in incl_c.items() if v[0]}
        res["self"] = {k: v[0] for k, v in self_c.items() if v[0]}
        res["syscalls"] = {k: v[1] for k, v in self_c.items() if v[1]}
        return res
    except Exception as e:  # noqa: BLE001  (reported, the other runs go on)
        res["error"] = f"{e}\n" + "\n".join((tmp / "router.log").read_text(errors="replace").splitlines()[-15:])
        return res
    finally:
        stop.set()
        abort.set()
        probing.clear()
        go.set()
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT if kind == "gcs" else signal.SIGTERM)
                proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
            except ProcessLookupError:
                pass
        log.close()
        rb.stop_processes(procs)
        if args.keep:
            res["tmp"] = str(tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


def per_message(burst, base, n):
    """(burst - baseline scaled to the burst's window) / n, per key."""
    scale = burst["window_s"] / base["window_s"]
    def diff(b, a):
        return {k: (b.get(k, 0) - a.get(k, 0) * scale) / n for k in set(b) | set(a)}
    return {"Ir": diff(burst["totals"], base["totals"]).get("Ir"),
            "sysCount": diff(burst["totals"], base["totals"]).get("sysCount"),
            "idle_Ir_per_s": base["totals"].get("Ir", 0) / base["window_s"],
            "inclusive": diff(burst["inclusive"], base["inclusive"]),
            "self": diff(burst["self"], base["self"]),
            "syscalls": diff(burst["syscalls"], base["syscalls"])}


# Frames below main and thread entry points: 100 % of everything, nothing to learn.
ROOT = re.compile(r"^(\(below main\)|__libc_start_main\S*|__libc_start_call_main|0x[0-9a-f]+|start_thread|clone3?"
                  r"|_start) \[")


# Self cost grouped by what it is: the first pattern that matches a function's name wins.
CATEGORIES = [
    ("allocation (malloc, free, realloc)", r"^(malloc|free|cfree|realloc|calloc|_int_malloc|_int_free|_int_realloc"
     r"|malloc_consolidate|tcache_\S*|unlink_chunk|__rust_alloc|__rust_dealloc|__rust_realloc|__libc_malloc"
     r"|__libc_free|operator new|operator delete|alloc::alloc::|alloc::raw_vec::|<alloc::raw_vec::)"),
    ("memcpy, memmove, memset, memcmp", r"^(__mem|mem(cpy|move|set|cmp)|__memcpy|__memset|__memmove|bcmp)"),
    ("hashing and hash maps (SipHash, hashbrown)", r"(sip::|hash_one|Hasher|hashbrown|HashMap|RandomState)"),
    ("clock reads and timers", r"(clock_gettime|Timespec|Instant|SystemTime|tokio::time|time::wheel|time::Driver"
     r"|TimerEntry|tokio::runtime::time)"),
    ("MAVLink message decoding (mavlink crate)", r"(mavlink::|MavMessage|_DATA)"),
    ("framing and CRC (fc::link::framer)", r"fc::link::"),
    ("JSON (serde)", r"(serde|json)"),
    ("channels (tokio::sync)", r"tokio::sync::"),
    ("system call wrappers", r"^(sendto|recvfrom|recv|send|epoll_wait|epoll_ctl|syscall|write|read|__libc_\S+"
     r"|futex\S*|__GI_\S*) \["),
    ("tokio scheduler and I/O driver", r"tokio::"),
    ("gcs's own code", r"^(gcs::|<gcs::)"),
    ("mavlink-router's own code", r"\[mavlink-routerd\]$"),
]


def categories(self_costs):
    out = {}
    for f, v in self_costs.items():
        if ROOT.match(f):
            continue
        cat = next((c for c, pat in CATEGORIES if re.search(pat, f)), "other")
        out[cat] = out.get(cat, 0) + v
    return out


def short(name, width=110):
    name = re.sub(r"::h[0-9a-f]{16}\b", "", name)
    return name if len(name) <= width else name[:width - 1] + "…"


def report(results, args):
    lines = [f"Callgrind: {args.frames} MAVLink 2 TIMESYNC frames at {args.rate:g} msg/s, vehicle in on UDP, "
             "two UDP clients out; counts of user-space instructions (Ir) and system calls of the whole router "
             "process, burst minus idle baseline of the same wall time, per frame.", "",
             "Under valgrind clock_gettime is a system call; natively it is a vDSO call that does not enter the "
             "kernel, so it is counted apart.", "",
             "| router | run | Ir per message | system calls per message | clock_gettime per message "
             "| idle Ir per s | window s (burst / baseline) "
             "| delivered udp1 / udp2 | p50 / p99 latency ms under callgrind | vehicle socket drops |",
             "|---|---:|---:|---:|---:|---:|---|---|---|---:|"]
    for r in results:
        if r.get("error"):
            lines.append(f"| {r['router']} | {r['run']} | failed: {r['error'].splitlines()[0]} | | | | | | | |")
            continue
        b = r["burst"]
        rx = [b["receivers"].get(k, {}) for k in ("udp1", "udp2")]
        lost = any(x.get("delivered") != args.frames for x in rx) or b.get("vehicle_socket_drops")
        # A router that fell behind has handled frames in batches: fewer instructions each than at ease.
        late = any((x.get("p50_ms") or 0) > 5 for x in rx)
        mark = (" (losses)" if lost else "") + (" (fell behind)" if late else "")
        clock = sum(v for f, v in r["pm"]["syscalls"].items() if f.startswith("clock_gettime"))
        lines.append(f"| {r['router']}{mark} | {r['run']} | {r['pm']['Ir']:,.0f} "
                     f"| {r['pm']['sysCount'] - clock:.2f} | {clock:.2f} | {r['pm']['idle_Ir_per_s']:,.0f} "
                     f"| {b['window_s']:.1f} / {r['base']['window_s']:.1f} "
                     f"| {' / '.join(str(x.get('delivered', '—')) for x in rx)} "
                     f"| {' / '.join(rb.fmt(x.get('p50_ms'), 2) for x in rx)} ; "
                     f"{' / '.join(rb.fmt(x.get('p99_ms'), 1) for x in rx)} "
                     f"| {b.get('vehicle_socket_drops')} |")
    for r in results:
        if r.get("error"):
            lines += ["", f"{r['router']} run {r['run']} failed: {r['error']}"]
            continue
        if r["run"] != 1:
            continue
        pm = r["pm"]
        total = pm["Ir"] or 1
        cats = sorted(((v, c) for c, v in categories(pm["self"]).items()), reverse=True)
        lines += ["", f"{r['router']}: self cost per message by kind", "", "| Ir per message | % | kind |",
                  "|---:|---:|---|"] + [f"| {v:,.0f} | {100 * v / total:.1f} | {c} |" for v, c in cats]
        for title, key, k in (("inclusive", "inclusive", args.top), ("self", "self", args.top),
                              ("system calls (self sysCount)", "syscalls", 12)):
            rows = sorted(((v, f) for f, v in pm[key].items()
                           if v > (0.05 if key == "syscalls" else total * 0.005) and not ROOT.match(f)),
                          reverse=True)[:k]
            lines += ["", f"{r['router']}: top functions by {title} per message", ""]
            if key == "syscalls":
                lines += ["| calls per message | function |", "|---:|---|"]
                lines += [f"| {v:.2f} | `{short(f)}` |" for v, f in rows]
            else:
                lines += ["| Ir per message | % | function |", "|---:|---:|---|"]
                lines += [f"| {v:,.0f} | {100 * v / total:.1f} | `{short(f)}` |" for v, f in rows]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--gcs", required=True, help="the gcs binary (target/release/gcs)")
    ap.add_argument("--mavlink-router", default=rb.MAVLINK_ROUTER,
                    help="mavlink-routerd (tests/bench/mavlink_router.sh); skipped if absent (default %(default)s)")
    ap.add_argument("--routers", default=None, help="comma-separated: gcs, mavlink-router (default both, "
                    "mavlink-router if its binary exists)")
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--rate", type=float, default=500.0, help="msg/s (default %(default)s)")
    ap.add_argument("--repeat", type=int, default=1, help="burst and baseline pairs per router")
    ap.add_argument("--settle-s", type=float, default=3.0, help="pause after the clients are seen, before zeroing")
    ap.add_argument("--quiet-s", type=float, default=2.0, help="the burst is over after this long without a frame")
    ap.add_argument("--startup-s", type=float, default=120.0)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", help="also write the raw results (without the per-function tables) here")
    ap.add_argument("--keep", action="store_true", help="keep each run's directory (the callgrind dumps, logs)")
    args = ap.parse_args()
    args.gcs = str(Path(args.gcs).resolve())
    if args.routers is None:
        routers = ["gcs"] + (["mavlink-router"] if os.access(args.mavlink_router, os.X_OK) else [])
    else:
        routers = [x for x in args.routers.split(",") if x]
    for kind in routers:
        path = args.gcs if kind == "gcs" else args.mavlink_router if kind == "mavlink-router" else None
        if path is None:
            ap.error(f"unknown router {kind}")
        if not os.access(path, os.X_OK):
            ap.error(f"{kind}: {path} not found or not executable")
    for tool in ("valgrind", "callgrind_control"):
        if not shutil.which(tool):
            ap.error(f"{tool} missing: apt-get install valgrind")
    if args.frames <= 0 or args.rate <= 0:
        ap.error("--frames and --rate must be positive")
    ctx = mp.get_context("fork")
    frames = rb.encode_stream(args.frames)
    results = []
    for kind in routers:
        for run in range(1, args.repeat + 1):
            t = time.monotonic()
            burst = run_one(ctx, kind, args.frames, None, args, frames)
            r = {"router": kind, "run": run, "burst": burst}
            if burst["error"]:
                r["error"] = burst["error"]
            else:
                base = run_one(ctx, kind, 0, burst["window_s"], args, frames)
                r["base"] = base
                if base["error"]:
                    r["error"] = base["error"]
                else:
                    # Per frame that entered the router: frames the kernel dropped on its vehicle socket never did.
                    r["routed"] = args.frames - (burst.get("vehicle_socket_drops") or 0)
                    r["pm"] = per_message(burst, base, r["routed"])
            results.append(r)
            print(f"{kind} run {run}: " + (r["error"].splitlines()[0] if r.get("error") else
                                           f"{r['pm']['Ir']:,.0f} Ir/message")
                  + f" ({time.monotonic() - t:.0f} s)", file=sys.stderr)
    if args.json:
        slim = [{k: v for k, v in r.items() if k not in ("pm",)} for r in results]
        for r, s in zip(results, slim):
            for part in ("burst", "base"):
                if part in s:
                    s[part] = {k: v for k, v in s[part].items() if k not in ("inclusive", "self", "syscalls")}
            if "pm" in r:
                s["per_message"] = {k: r["pm"][k] for k in ("Ir", "sysCount", "idle_Ir_per_s")}
        Path(args.json).write_text(json.dumps(slim, indent=1, default=str))
    print(report(results, args))


if __name__ == "__main__":
    main()

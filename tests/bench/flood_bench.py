#!/usr/bin/env python3
"""Flood benchmark of `fc-sitl run` (issue 11, item 4): how much telemetry a
client still gets, and how much CPU the vehicle burns, while another socket
floods its UDP port with garbage.

Run from the repository root (the .venv of tests/python/requirements.txt;
FC_SITL or --fc-sitl names the binary, debug or release):

    .venv/bin/python tests/bench/flood_bench.py [--fc-sitl target/release/fc-sitl] \
        [--seconds 10] [--rate 2e6] [--size 1024] [--cases baseline,fe,random] [--json FILE]

For each case a fresh `fc-sitl run` is started on a free loopback port with
a parameter file of its own. A pymavlink client sends GCS heartbeats (1 Hz)
and counts ATTITUDE; once the vehicle streams, a flooder process (its own
socket, so the vehicle learns it as a second client) sends datagrams of
`--size` bytes at `--rate` bytes/s on an absolute schedule for `--seconds`:

  * baseline: no flood;
  * fe: every byte 0xFE (MAVLink 1's start byte: each one is a candidate frame);
  * random: bytes from a seeded generator (a 4 MiB pool, sent in turn).

Over the flood window it reports: the flood rate achieved; ATTITUDE per wall
second and per second of the vehicle's clock (time_boot_ms; distinct
samples), the vehicle seconds per wall second (fc-sitl paces its simulation
to real time; a starved loop falls behind and its clock runs slow), the
longest wall-clock gap between two ATTITUDE, fc-sitl's CPU from
/proc/PID/stat (utime + stime deltas; 100 % = one core) and the vehicle's
SYS_STATUS load. It prints the binary's mtime and hash and the git commit of
this script's tree (pass --note to say what the binary was built from), since
the decoder changes.
Every loop is bounded by a deadline.
"""

import argparse
import hashlib
import json
import multiprocessing
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
CLK_TCK = os.sysconf("SC_CLK_TCK")


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime (fields 14, 15)


def flood(port, kind, rate, size, seconds, seed, out):
    """In its own process: send `kind` datagrams at `rate` bytes/s for `seconds`."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    if kind == "fe":
        pool = [b"\xfe" * size]
    else:
        rng = random.Random(seed)
        blob = rng.randbytes(4 << 20)
        pool = [blob[i:i + size] for i in range(0, len(blob) - size + 1, size)]
    period = size / rate
    sent = errors = 0
    start = time.monotonic()
    end = start + seconds
    i = 0
    while True:
        now = time.monotonic()
        if now >= end:
            break
        due = start + sent * period
        if due > now:
            time.sleep(min(due - now, end - now))
            continue
        # Behind schedule: at most 10 ms of backlog at once, then move on.
        if now - due > 0.010:
            skipped = int((now - due - 0.010) / period)
            start += skipped * period
        try:
            sock.sendto(pool[i % len(pool)], ("127.0.0.1", port))
        except OSError:
            errors += 1
        sent += 1
        i += 1
    elapsed = time.monotonic() - (end - seconds)
    out.put({"datagrams": sent, "bytes": sent * size, "seconds": elapsed, "errors": errors})


class Client:
    """The ground station: GCS heartbeats, every message kept with its wall time."""

    def __init__(self, port):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.att = []  # (monotonic, time_boot_ms)
        self.sys_status = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._rx, daemon=True), threading.Thread(target=self._beat, daemon=True)]
        for t in self.threads:
            t.start()

    def _beat(self):
        while not self.stop.is_set():
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink.MAV_STATE_ACTIVE)
            self.stop.wait(1.0)

    def _rx(self):
        while not self.stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                return
            if m is None:
                continue
            t = time.monotonic()
            if m.get_type() == "ATTITUDE":
                with self.lock:
                    self.att.append((t, m.time_boot_ms))
            elif m.get_type() == "SYS_STATUS":
                with self.lock:
                    self.sys_status.append((t, m))

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(2)
        self.conn.close()


def run_case(exe, kind, args, workdir):
    port = free_udp_port()
    log_path = os.path.join(workdir, f"fc-sitl-{kind}.log")
    log = open(log_path, "wb")
    proc = subprocess.Popen([exe, "run", "--listen", f"127.0.0.1:{port}", "--param-file",
                             os.path.join(workdir, f"params-{kind}.bin")],
                            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
    client = Client(port)
    try:
        deadline = time.monotonic() + 10
        while not client.att:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"fc-sitl sent no ATTITUDE within 10 s ({kind}); log {log_path}")
            time.sleep(0.05)
        time.sleep(1.0)  # settle
        q = multiprocessing.Queue()
        flooder = None
        if kind != "baseline":
            flooder = multiprocessing.Process(target=flood, args=(port, kind, args.rate, args.size, args.seconds,
                                                                  args.seed, q), daemon=True)
            flooder.start()
        load0 = open("/proc/loadavg").read().split()[0]
        t0, c0 = time.monotonic(), cpu_seconds(proc.pid)
        time.sleep(args.seconds)
        t1, c1 = time.monotonic(), cpu_seconds(proc.pid)
        flood_stats = {"datagrams": 0, "bytes": 0, "seconds": args.seconds, "errors": 0}
        recovery_ms = None
        if flooder:
            flooder.join(args.seconds + 10)
            if flooder.is_alive():
                flooder.kill()
                raise RuntimeError("the flooder did not finish")
            flood_stats = q.get(timeout=5)
            # After the flood: how long until ATTITUDE flows again (at most 10 s).
            t_end = time.monotonic()
            while time.monotonic() < t_end + 10 and proc.poll() is None:
                with client.lock:
                    after = [t for t, _ in client.att[-5:] if t > t_end]
                if after:
                    recovery_ms = (after[0] - t_end) * 1000
                    break
                time.sleep(0.01)
        alive = proc.poll() is None
    finally:
        client.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        log.close()
    with client.lock:
        att = [(t, ms) for t, ms in client.att if t0 <= t <= t1]
        loads = [m.load for t, m in client.sys_status if t0 <= t <= t1]
    wall = t1 - t0
    stamps = sorted({ms for _, ms in att})
    vspan = (stamps[-1] - stamps[0]) / 1000 if len(stamps) > 1 else 0.0
    times = [t for t, _ in att]
    gap = max((b - a for a, b in zip(times, times[1:])), default=wall)
    return {
        "case": kind,
        "flood_MB_s": flood_stats["bytes"] / flood_stats["seconds"] / 1e6,
        "flood_datagrams_s": flood_stats["datagrams"] / flood_stats["seconds"],
        "attitude_hz_wall": len(att) / wall,
        "attitude_hz_vehicle": (len(stamps) - 1) / vspan if vspan > 0 else 0.0,
        "vehicle_s_per_wall_s": vspan / wall,
        "largest_gap_ms": gap * 1000,
        "cpu_percent": (c1 - c0) / wall * 100,
        "sys_status_load_permille": max(loads) if loads else None,
        "loadavg_1min_at_start": float(load0),
        "alive": alive,
        "recovery_ms": recovery_ms,
    }


def describe_binary(exe):
    st = os.stat(exe)
    h = hashlib.sha256(open(exe, "rb").read()).hexdigest()[:16]
    root = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", "../../fc"], capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit, dirty = "?", ""
    return (f"binary {exe}\n  mtime {time.strftime('%Y-%m-%d %H:%M:%S %z', time.localtime(st.st_mtime))}, "
            f"{st.st_size} bytes, sha256 {h}; tree of this script at {commit}"
            f"{' (fc/ has uncommitted changes)' if dirty else ''}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fc-sitl", default=os.environ.get("FC_SITL", "target/debug/fc-sitl"))
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=2e6, help="flood bytes per second")
    ap.add_argument("--size", type=int, default=1024, help="bytes per datagram")
    ap.add_argument("--cases", default="baseline,fe,random")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--json", help="also write the rows here")
    ap.add_argument("--note", default="", help="printed with the binary (e.g. the commit it was built from)")
    args = ap.parse_args()
    exe = os.path.abspath(args.fc_sitl)
    if not os.access(exe, os.X_OK):
        sys.exit(f"{exe} is not an executable (build it, or pass --fc-sitl / FC_SITL)")
    print(describe_binary(exe) + (f"\n  {args.note}" if args.note else ""))
    print(f"flood {args.rate / 1e6:g} MB/s in {args.size}-byte datagrams, {args.seconds:g} s per case; "
          f"{os.cpu_count()} CPUs; load average {open('/proc/loadavg').read().split()[0]} at start\n")
    rows = []
    with tempfile.TemporaryDirectory(prefix="flood-bench-") as workdir:
        for kind in args.cases.split(","):
            rows.append(run_case(exe, kind, args, workdir))
    print("| case | flood MB/s (achieved) | datagrams/s | ATTITUDE Hz (wall) | ATTITUDE Hz (vehicle clock) "
          "| vehicle s / wall s | longest gap ms (wall) | fc-sitl CPU % | ATTITUDE again after the flood, ms | load avg |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["case"] == "baseline":
            recovery = "-"
        else:
            recovery = "not within 10 s" if r["recovery_ms"] is None else f"{r['recovery_ms']:.0f}"
        print(f"| {r['case']} | {r['flood_MB_s']:.2f} | {r['flood_datagrams_s']:.0f} | {r['attitude_hz_wall']:.1f} "
              f"| {r['attitude_hz_vehicle']:.1f} | {r['vehicle_s_per_wall_s']:.3f} | {r['largest_gap_ms']:.0f} "
              f"| {r['cpu_percent']:.1f} | {recovery} | {r['loadavg_1min_at_start']:.2f} |")
    for r in rows:
        if not r["alive"]:
            print(f"{r['case']}: fc-sitl had exited during the case!")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"binary": describe_binary(exe), "args": vars(args), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()

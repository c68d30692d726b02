#!/usr/bin/env python3
"""Soak bench of the gcs daemon: minutes of heavy routing with every kind of
client at once, printing what a long flight day would show.

Run (from the repository root, after `cargo build --release -p gcs -p fc`;
the .venv of tests/python/requirements.txt):

    .venv/bin/python tests/bench/soak.py --gcs target/release/gcs \\
        --fc-sitl target/release/fc-sitl [--minutes 10] [--rate 30000]

The setup, all on 127.0.0.1:
  * the vehicle: a real `fc-sitl run` on gcs's `--link` (ATTITUDE at 100 Hz
    and the rest of its telemetry);
  * load: a companion computer (system 250) on its own udpin endpoint sends
    `--rate` TUNNEL frames a second, each with a counter, addressed to the
    load sink (system 200, on another udpin endpoint): routed traffic that
    the vehicle never sees;
  * eight clients: the load sink (a raw socket in a process of its own
    that counts the TUNNEL counters, as no Python parser keeps up with
    30 k msg/s; the sender too has its own process), a pymavlink
    ground station and a MAVSDK client (mavsdk_server over gRPC) on udpin
    endpoints of their own, four WebSocket streams with the dashboard's
    filter, an HTTP poller (vehicle, link and attitude at 10 Hz), and a
    record of 1000 samples at 0.01 s started every minute.

It prints gcs's memory (RSS) at start, each minute and at the end, the load frames lost, the
vehicle's ATTITUDE frames lost at the pymavlink client (from their sequence
numbers), the MAVSDK attitude rate, WebSocket frames and lag notes, HTTP
errors and the slowest answer, each record's sequence gaps, and gcs's CPU.
"""

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
MARK = 0x5A
SINK_SYS, COMPANION_SYS = 200, 250


def free_port(kind=socket.SOCK_DGRAM):
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def heartbeat(mav):
    return mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                mavlink.MAV_STATE_ACTIVE).pack(mav)


def tunnel_frames(seq0=0):
    """TUNNEL frames to the sink with counter k, made by patching one
    pymavlink-encoded frame (its sequence, its counter, then the CRC by
    fastcrc): a few microseconds a frame, where pymavlink's encoder takes
    tens. The payload is 128 bytes: the marker, the counter, a last non-zero
    byte (MAVLink 2 would trim a zero counter's bytes), then zeros."""
    from fastcrc import crc16
    mav = mavlink.MAVLink(None, srcSystem=COMPANION_SYS, srcComponent=191)
    payload = bytes([MARK]) + struct.pack("<I", 0) + b"\xff" + bytes(122)
    template = bytearray(mav.tunnel_encode(SINK_SYS, 0, 0, 6, payload).pack(mav))
    extra = bytes([mavlink.MAVLink_tunnel_message.crc_extra])
    assert template[0] == 0xFD and template[15] == MARK

    def frame(k):
        template[4] = (seq0 + k) & 0xFF
        struct.pack_into("<I", template, 16, k)
        crc = crc16.mcrf4xx(bytes(template[1:-2]) + extra)
        struct.pack_into("<H", template, len(template) - 2, crc)
        return bytes(template)
    return frame


def sender_main(port, rate, seconds, sent):
    """The companion, in a process of its own: TUNNEL frames to the sink at
    `rate`, in bursts of 1 ms, and a HEARTBEAT a second."""
    mav = mavlink.MAVLink(None, srcSystem=COMPANION_SYS, srcComponent=191)
    frame = tunnel_frames()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 8 << 20)
    dest = ("127.0.0.1", port)
    for _ in range(3):
        s.sendto(heartbeat(mav), dest)
    t0 = time.monotonic()
    next_hb, n = t0, 0
    while True:
        now = time.monotonic()
        if now - t0 > seconds:
            break
        if now >= next_hb:
            s.sendto(heartbeat(mav), dest)
            next_hb += 1.0
        due = int((now - t0) * rate)
        while n < due:
            s.sendto(frame(n), dest)
            n += 1
        sent.value = n
        time.sleep(0.001)
    sent.value = n


def sink_main(port, stop, received, ready):
    """The load sink, in a process of its own: counts distinct TUNNEL
    counters (header and payload at fixed offsets of MAVLink 2; no parser)."""
    mav = mavlink.MAVLink(None, srcSystem=SINK_SYS, srcComponent=190)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    s.settimeout(0.2)
    dest = ("127.0.0.1", port)
    seen = bytearray()
    count, last_hb = 0, 0
    ready.set()
    while not stop.is_set():
        if time.monotonic() - last_hb > 1.0:
            s.sendto(heartbeat(mav), dest)
            last_hb = time.monotonic()
            received.value = count
        try:
            data = s.recv(65536)
        except socket.timeout:
            continue
        # TUNNEL (385): payload_type(2) target(2) length(1) then payload.
        if len(data) > 20 and data[0] == 0xFD and data[7:10] == b"\x81\x01\x00" and data[15] == MARK:
            k = struct.unpack_from("<I", data, 16)[0]
            if k >= len(seen):
                seen.extend(bytes(k + 1 - len(seen) + 65536))
            if not seen[k]:
                seen[k] = 1
                count += 1
    received.value = count


class Gcs:
    def __init__(self, args, tmp):
        self.http = free_port(socket.SOCK_STREAM)
        self.load_in, self.sink, self.gs, self.sdk = (free_port() for _ in range(4))
        self.sitl_port = free_port()
        self.sitl = subprocess.Popen([args.fc_sitl, "run", "--listen", f"127.0.0.1:{self.sitl_port}",
                                      "--param-file", f"{tmp}/params.bin"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cmd = [args.gcs, "--data-dir", f"{tmp}/gcs", "--http", f"127.0.0.1:{self.http}",
               "--link", f"udp:127.0.0.1:{self.sitl_port}", "--no-default-endpoints"]
        for p in (self.load_in, self.sink, self.gs, self.sdk):
            cmd += ["--endpoint", f"udpin:127.0.0.1:{p}"]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for line in self.proc.stdout:
            if "dashboard and API on" in line:
                break
        threading.Thread(target=lambda: [None for _ in self.proc.stdout], daemon=True).start()
        self.token = open(f"{tmp}/gcs/api-token").read().strip()

    def api(self, method, path, body=None):
        req = urllib.request.Request(f"http://127.0.0.1:{self.http}/api/v1{path}", method=method,
                                     data=None if body is None else json.dumps(body).encode(),
                                     headers={"Authorization": f"Bearer {self.token}",
                                              "Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read())

    def stop(self):
        for p in (self.proc, self.sitl):
            p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()


class GroundStation(threading.Thread):
    """pymavlink on its udpin endpoint: ATTITUDE frames lost, from their
    time_boot_ms (the vehicle sends one every 10 ms)."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.stamps = set()
        self.stop = False

    def run(self):
        last_hb = 0
        while not self.stop:
            if time.monotonic() - last_hb > 1.0:
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            m = self.conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == 1:
                self.stamps.add(m.time_boot_ms)

    def lost(self):
        if len(self.stamps) < 2:
            return 0, len(self.stamps)
        want = (max(self.stamps) - min(self.stamps)) // 10 + 1
        return want - len(self.stamps), want


async def mavsdk_client(port, seconds, out):
    """The native MAVSDK (mavsdk 4) as a ground station: attitude updates a second."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await asyncio.wait_for(sdk.add_any_connection(f"udpout://127.0.0.1:{port}"), 5)
        system = await asyncio.wait_for(sdk.first_autopilot(timeout_s=10), 12)
        n = 0
        t0 = time.monotonic()
        async for _ in TelemetryAsync(system).subscribe_attitude_euler():
            n += 1
            if time.monotonic() - t0 > seconds:
                break
        out["mavsdk_attitude_hz"] = n / (time.monotonic() - t0)


def ws_client(port, seconds, out, i):
    import websocket
    ws = websocket.create_connection(
        f"ws://127.0.0.1:{port}/api/v1/stream?filter=%5E(ATTITUDE%7CATTITUDE_TARGET%7CSERVO_OUTPUT_RAW)%24", timeout=5)
    frames = lagged = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        msg = ws.recv()
        if msg.startswith('{"lagged"'):
            lagged += json.loads(msg)["lagged"]
        else:
            frames += 1
    ws.close()
    out[f"ws{i}"] = (frames / seconds, lagged)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gcs", default="target/release/gcs")
    ap.add_argument("--fc-sitl", default="target/release/fc-sitl")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=int, default=30000)
    args = ap.parse_args()
    seconds = args.minutes * 60
    tmp = tempfile.mkdtemp(prefix="vetor-soak-")
    g = Gcs(args, tmp)
    out = {}
    try:
        time.sleep(2.0)
        stop_sink, sink_ready = mp.Event(), mp.Event()
        sent, received = mp.Value("q", 0), mp.Value("q", 0)
        sink = mp.Process(target=sink_main, args=(g.sink, stop_sink, received, sink_ready), daemon=True)
        sink.start()
        sink_ready.wait(10)
        gs = GroundStation(g.gs)
        gs.start()
        time.sleep(2.0)
        rss0, cpu0, t0 = rss_mib(g.proc.pid), cpu_s(g.proc.pid), time.monotonic()
        sender = mp.Process(target=sender_main, args=(g.load_in, args.rate, seconds, sent), daemon=True)
        sender.start()
        workers = [threading.Thread(target=ws_client, args=(g.http, seconds, out, i), daemon=True) for i in range(4)]
        workers.append(threading.Thread(target=lambda: asyncio.run(mavsdk_client(g.sdk, seconds, out)), daemon=True))
        for w in workers:
            w.start()
        http_errors, slowest, polls, records = 0, 0.0, 0, []
        next_record = time.monotonic() + 5
        rss_each_minute, next_rss = [], t0 + 60
        while time.monotonic() - t0 < seconds:
            for path in ("/vehicle", "/link", "/attitude"):
                started = time.monotonic()
                try:
                    g.api("GET", path)
                except Exception:  # noqa: BLE001 - every failure counts
                    http_errors += 1
                slowest = max(slowest, time.monotonic() - started)
                polls += 1
            if time.monotonic() >= next_rss:
                rss_each_minute.append(round(rss_mib(g.proc.pid), 1))
                next_rss += 60
            if time.monotonic() >= next_record:
                try:
                    records.append(g.api("POST", "/records", {"samples": 1000, "period_s": 0.01})["id"])
                except Exception:  # noqa: BLE001
                    http_errors += 1
                next_record += 60
            time.sleep(0.1)
        sender.join()
        time.sleep(2.0)  # the last frames in flight
        stop_sink.set()
        sink.join(5)
        rss1, cpu1, t1 = rss_mib(g.proc.pid), cpu_s(g.proc.pid), time.monotonic()
        for w in workers:
            w.join(30)
        gaps = []
        for r in records:
            meta = {}
            for _ in range(300):  # stored when it ends (404 until then)
                try:
                    meta = g.api("GET", f"/records/{r}")
                    break
                except urllib.error.HTTPError:
                    time.sleep(0.1)
            gaps.append((meta.get("sample_count"), meta.get("sequence_gaps")))
        link = g.api("GET", "/link")
    finally:
        g.stop()
    lost = sent.value - received.value
    print(f"soak: {args.minutes:g} min, {sent.value} load frames at {sent.value / seconds:.0f} msg/s, "
          f"eight clients")
    print(f"  gcs RSS: {rss0:.1f} MiB at start, {rss1:.1f} MiB at end; CPU {(cpu1 - cpu0) / (t1 - t0):.2f} core")
    print(f"  gcs RSS each minute (MiB): {rss_each_minute}")
    print(f"  load frames lost: {lost} of {sent.value} ({100 * lost / max(sent.value, 1):.4f} %)")
    att_lost, att_want = gs.lost()
    print(f"  pymavlink: ATTITUDE lost {att_lost} of {att_want}")
    print(f"  MAVSDK: {out.get('mavsdk_attitude_hz', float('nan')):.1f} attitude/s")
    for i in range(4):
        hz, lag = out.get(f"ws{i}", (float("nan"), None))
        print(f"  WebSocket {i + 1}: {hz:.1f} frames/s, {lag} lost to lag")
    print(f"  HTTP poller: {polls} requests, {http_errors} errors, slowest {slowest * 1000:.0f} ms")
    print(f"  records: {len(records)}, (samples, sequence_gaps) each: {gaps}")
    print(f"  channels: {json.dumps(link.get('channels'))}")
    eps = {e['name']: (e['tx_dropped'], e['rx_frames']) for e in link['endpoints']}
    print(f"  endpoints (tx_dropped, rx_frames): {eps}")
    gs.stop = True


if __name__ == "__main__":
    sys.exit(main())

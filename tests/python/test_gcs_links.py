"""gcs's other link kinds and its telemetry log's rotation, end to end: a
vehicle over TCP (fc-sitl behind a TCP server that carries its bytes), a
client on a `udpout` endpoint, and the session .tlog split into parts at
`--tlog-rotate-mib`, every part whole."""

import select
import socket
import threading
import time

from pymavlink import mavutil

from conftest import free_tcp_port, free_udp_port

mavlink = mavutil.mavlink


class TcpToUdp:
    """A TCP server on loopback whose one client's bytes go to a UDP vehicle
    and back: a vehicle reached over TCP (as a telemetry bridge would serve it)."""

    def __init__(self, udp_port):
        self.port = free_tcp_port()
        self.vehicle = ("127.0.0.1", udp_port)
        self.server = socket.create_server(("127.0.0.1", self.port))
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.stopped = threading.Event()
        self.bytes = [0, 0]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        self.server.settimeout(0.2)
        while not self.stopped.is_set():
            try:
                conn, _ = self.server.accept()
            except (socket.timeout, OSError):
                continue
            with conn:
                self._carry(conn)

    def _carry(self, conn):
        while not self.stopped.is_set():
            try:
                ready, _, _ = select.select([conn, self.udp], [], [], 0.1)
                if conn in ready:
                    data = conn.recv(4096)
                    if not data:
                        return
                    self.udp.sendto(data, self.vehicle)
                    self.bytes[0] += len(data)
                if self.udp in ready:
                    data, _ = self.udp.recvfrom(4096)
                    conn.sendall(data)
                    self.bytes[1] += len(data)
            except OSError:
                return

    def stop(self):
        self.stopped.set()
        self.server.close()
        self.udp.close()


def test_a_vehicle_over_tcp_is_seen_and_set(sitl, start_gcs):
    bridge = TcpToUdp(sitl.port)
    try:
        g = start_gcs(link=f"tcp:127.0.0.1:{bridge.port}")
        vehicle = g.get("/vehicle")
        assert vehicle["connected"] and vehicle["heartbeat"]["system_id"] == 1, vehicle
        r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
        assert r.status == 200 and r.json()["confirmed"], r
        t0 = g.get("/attitude")["time_boot_ms"]
        g.wait_until("telemetry over TCP", lambda: g.get("/attitude")["time_boot_ms"] > t0 + 1000, 5)
    finally:
        bridge.stop()
    assert bridge.bytes[0] > 0 and bridge.bytes[1] > 10_000, bridge.bytes


def test_a_client_on_a_udpout_endpoint_gets_the_stream_and_is_answered(start_gcs):
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250, source_component=190)
    try:
        g = start_gcs(extra_args=["--endpoint", f"udpout:127.0.0.1:{port}"])
        att = client.recv_match(type="ATTITUDE", blocking=True, timeout=5)
        assert att is not None and att.get_srcSystem() == 1, att
        # The daemon sends first, to the address given; the client answers there.
        deadline = time.monotonic() + 5
        answer = None
        while answer is None and time.monotonic() < deadline:
            client.mav.param_request_read_send(1, 1, b"PP_ZETA", -1)
            end = time.monotonic() + 0.5
            while answer is None and time.monotonic() < end:
                m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
                answer = m if m is not None and m.param_id == "PP_ZETA" else None
        assert answer is not None, "the vehicle's answer did not come back through the udpout endpoint"
        assert g.state() == "running"
    finally:
        client.close()


def test_the_session_tlog_rotates_into_whole_parts(start_gcs, tmp_path):
    g = start_gcs(extra_args=["--tlog-rotate-mib", "1"])
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{g.udpin_ports[0]}", source_system=250,
                                        source_component=190)
    try:
        client.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        # About 1.9 MB of frames through the daemon (each is logged): past a rotation.
        for k in range(60_000):
            client.mav.named_value_int_send(k, b"FILL", k)
            if k % 2000 == 0:
                time.sleep(0.02)  # let the daemon keep up
    finally:
        client.close()
    tlogs = g.data_dir / "tlogs"
    g.wait_until("a second part", lambda: len(list(tlogs.glob("*.tlog"))) >= 2, 10)
    g.stop()
    parts = sorted(tlogs.glob("*.tlog"), key=lambda p: p.stat().st_mtime)
    fills = 0
    for p in parts:
        size = p.stat().st_size
        assert size <= (1 << 20) + 300, f"{p.name} is {size} B, past the 1 MiB rotation by more than a record"
        log = mavutil.mavlink_connection(str(p))
        while True:
            m = log.recv_match()
            if m is None:
                break
            assert m.get_type() != "BAD_DATA", f"{p.name}: a record cut in two at the rotation"
            fills += m.get_type() == "NAMED_VALUE_INT"
    # UDP on a busy machine may drop some of a burst before the daemon reads
    # it; what reached the daemon is logged across the parts.
    assert fills >= 30_000, f"{fills} of 60,000 frames logged"

"""gcs under spoofed and excessive input on its own ports: thousands of
source addresses on a udpin endpoint, a sweep of every system and component
id, a heartbeat of another system claiming to be armed, and parameter values
that are not the vehicle's. The daemon stays bounded, keeps the real
client's stream and never takes another system for the vehicle."""

import os
import socket
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS")


def encoder(system_id, component_id=1):
    """A pymavlink encoder whose frames we send from sockets of our own."""
    return mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)


def heartbeat_frame(mav, mavtype=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID, base_mode=0):
    return mav.heartbeat_encode(mavtype, autopilot, base_mode, 0, mavlink.MAV_STATE_ACTIVE).pack(mav)


def attitude_stamps(link, mark):
    return [m.time_boot_ms for m in link.messages("ATTITUDE", since=mark)]


def test_ten_thousand_spoofed_udpin_addresses_neither_take_the_real_clients_place_nor_grow_the_daemon(
        start_gcs, gcs_client):
    g = start_gcs()
    client = gcs_client(g)
    client.wait("ATTITUDE", timeout=3)
    client.pump(1.0)
    rss0 = rss_kib(g.proc.pid)
    mark = client.mark()
    frame = heartbeat_frame(encoder(200))
    port = g.udpin_ports[0]
    started = time.monotonic()
    for k in range(10_000):
        # Every source address its own: 127.0.0.0/8 is all loopback.
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((f"127.{1 + k // 62_500}.{(k // 250) % 250}.{k % 250 + 1}", 0))
        s.sendto(frame, ("127.0.0.1", port))
        s.close()
        if k % 500 == 0:
            client.pump(0.001)
    flood_s = time.monotonic() - started
    client.pump(2.0)
    link = g.get("/link")["endpoints"][1]
    rss1 = rss_kib(g.proc.pid)
    stamps = attitude_stamps(client, mark)
    expected = (stamps[-1] - stamps[0]) // 10 + 1
    kept = len(set(stamps)) / expected
    assert kept >= 0.999, f"the real client kept {100 * kept:.2f} % of its ATTITUDE stream over a {flood_s:.1f} s flood"
    assert link["peers"] <= 64 and link["peers_evicted"] + link["peers_refused"] >= 10_000 - 64, link
    # 64 peers with their decoders and a bounded routing table: a few MB at most.
    assert rss1 - rss0 < 16 * 1024, f"memory grew {rss1 - rss0} KiB"
    # Recovered: the spoofed peers (one frame each) are forgotten within their probation.
    g.wait_until("the spoofed peers forgotten", lambda: g.get("/link")["endpoints"][1]["peers"] <= 2, 3)
    assert g.get("/vehicle")["heartbeat"]["system_id"] == 1


def test_datagrams_without_a_valid_frame_teach_the_udpin_endpoint_no_peer(start_gcs):
    g = start_gcs()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.1)
    for _ in range(50):
        s.sendto(b"\xfe" * 40, ("127.0.0.1", g.udpin_ports[0]))
        s.sendto(b"\x00", ("127.0.0.1", g.udpin_ports[0]))
    got = 0
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        try:
            s.recvfrom(4096)
            got += 1
        except socket.timeout:
            pass
    assert got == 0, f"{got} datagrams streamed back to an address that sent no valid frame"
    assert g.get("/link")["endpoints"][1]["ignored_datagrams"] >= 100


def test_a_sweep_of_every_system_and_component_keeps_the_store_bounded_and_messages_fast(start_gcs):
    g = start_gcs()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    rss0 = rss_kib(g.proc.pid)
    for sysid in range(1, 256):
        frames = b"".join(heartbeat_frame(encoder(sysid, comp)) for comp in range(256))
        for at in range(0, len(frames), 1400):
            s.sendto(frames[at:at + 1400], ("127.0.0.1", g.udpin_ports[0]))
        time.sleep(0.002)
    time.sleep(1.0)
    started = time.monotonic()
    r = g.request("GET", "/messages")
    took = time.monotonic() - started
    assert r.status == 200, r
    msgs = r.json()["messages"]
    assert len(msgs) <= 1024, len(msgs)
    assert len(r.text) < 2_000_000 and took < 1.0, f"{len(r.text)} bytes in {took:.2f} s"
    assert any(m["name"] == "ATTITUDE" and m["system_id"] == 1 for m in msgs), "the vehicle's messages stay"
    assert rss_kib(g.proc.pid) - rss0 < 32 * 1024
    others = g.get("/vehicle")["other_systems"]
    assert len(others) <= 32 and g.get("/vehicle")["heartbeat"]["system_id"] == 1


def test_a_spoofed_armed_heartbeat_of_another_system_is_listed_never_taken_for_the_vehicle(start_gcs):
    g = start_gcs()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    for _ in range(5):
        s.sendto(heartbeat_frame(encoder(99), mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, armed),
                 ("127.0.0.1", g.udpin_ports[0]))
        time.sleep(0.1)
    # Even one that claims to be the vehicle's own system, from a client endpoint.
    s.sendto(heartbeat_frame(encoder(1), mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, armed),
             ("127.0.0.1", g.udpin_ports[0]))
    time.sleep(0.3)
    v = g.get("/vehicle")
    assert v["heartbeat"]["system_id"] == 1 and not v["armed"], v
    assert any(o["system_id"] == 99 for o in v["other_systems"]), v["other_systems"]
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
    assert r.status == 200 and r.json()["confirmed"], r


def test_spoofed_param_values_change_nothing_in_the_cache_or_the_export(start_gcs):
    g = start_gcs()
    before = {p["name"]: p["value"] for p in g.get("/params")["params"]}
    mav = encoder(1, 1)  # the vehicle's own ids, from a client endpoint
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for name, value in [(b"PP_OMEGA_N", 99.0), (b"NOT_A_PARAM", 1.0), (b"EVIL\nLINE", 2.0)]:
        s.sendto(mav.param_value_encode(name, value, mavlink.MAV_PARAM_TYPE_REAL32, 60, 4).pack(mav),
                 ("127.0.0.1", g.udpin_ports[0]))
    time.sleep(0.5)
    after = {p["name"]: p["value"] for p in g.get("/params")["params"]}
    assert after == before, {k: (before.get(k), v) for k, v in after.items() if before.get(k) != v}
    export = g.request("GET", "/params.params").text
    names = [line.split()[2] for line in export.splitlines() if line and not line.startswith("#")]
    assert "NOT_A_PARAM" not in export and "EVIL" not in export, export[-300:]
    from_table = {p["name"] for p in g.get("/params")["params"]}
    assert set(names) <= from_table, set(names) - from_table

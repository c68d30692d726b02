"""The session .tlog of gcs on the disk: frames are there within a second
with none coming after them, and every one received before a stop; on a
full disk (a 1 MiB tmpfs, which needs root) and past a file-size limit
(RLIMIT_FSIZE, for anyone) what was written stays whole, the daemon keeps
routing, /api/v1/link shows the error, and the log goes on in new parts
with nothing lost. Fixtures are in conftest.py; environment as for
test_gcs.py (GCS and FC_SITL).
"""

import resource
import signal
import subprocess
import time

import pytest
from pymavlink import mavutil  # MAVLink 2: conftest set MAVLINK20 before this import

from test_gcs import tlog_messages, tlog_records

mavlink = mavutil.mavlink


def named_values(path, name):
    return [m.value for m in tlog_messages(path, "NAMED_VALUE_INT") if m.name == name]


def send_burst(gcs, name, count, total):
    """`count` NAMED_VALUE_INT frames from a client on the udpin endpoint;
    returns once the daemon has taken `total` of them in all (its store
    counted them, and the router hands each to the log as it does)."""
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs.udpin_ports[0]}", source_system=250,
                                        source_component=190)
    try:
        for k in range(count):
            client.mav.named_value_int_send(k, name.encode(), k)
    finally:
        client.close()

    def counted():
        got = [m for m in gcs.get("/messages/NAMED_VALUE_INT")["messages"] if m["system_id"] == 250]
        return got and got[0]["count"] >= total
    gcs.wait_until(f"{count} {name} frames taken", counted, 5, interval=0.02)


def test_frames_are_in_the_tlog_within_a_second_with_none_after_them_and_all_of_them_at_a_stop(start_gcs, sitl):
    g = start_gcs(link=f"udp:127.0.0.1:{sitl.port}")
    sitl.proc.send_signal(signal.SIGSTOP)  # the vehicle falls silent: no frame comes to push the log on
    try:
        tlog = g.tlog_path()
        send_burst(g, "A", 100, 100)
        taken = time.monotonic()
        g.wait_until("the burst on the disk", lambda: named_values(tlog, "A") == list(range(100)), 1.0, interval=0.05)
        assert time.monotonic() - taken < 1.0
        send_burst(g, "B", 100, 200)
        g.stop()  # Ctrl-C right after: what was taken must be written before the process ends
    finally:
        sitl.proc.send_signal(signal.SIGCONT)
    assert named_values(tlog, "B") == list(range(100)), "frames taken before the stop are missing from the tlog"


def whole_records(path):
    """The records of a tlog part, which must end on a whole record and read
    back in pymavlink without a bad frame."""
    data = path.read_bytes()
    records = tlog_records(data)
    assert sum(8 + len(f) for _, f in records) == len(data), f"{path.name}: a record cut at its end"
    bad = [m for m in tlog_messages(path) if m.get_type() == "BAD_DATA"]
    assert not bad, f"{path.name}: {bad[0]}"
    return records


def attitude_times(parts):
    """The vehicle's ATTITUDE time_boot_ms through the parts, in log order."""
    out = []
    for p in parts:
        out += [m.time_boot_ms for m in tlog_messages(p, "ATTITUDE") if m.get_srcSystem() == 1]
    return out


def assert_routing(gcs, gcs_client):
    link = gcs_client(gcs)
    link.wait("ATTITUDE", timeout=3)
    r = gcs.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
    assert r.status == 200 and r.json()["value"] == 12.5, r


def tlog_state(gcs):
    link = gcs.get("/link")
    assert "tlog" in link, f"/api/v1/link has no tlog state: {sorted(link)}"
    return link["tlog"]


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs where the daemon's tlogs go, all but 48 KiB of it taken by a ballast file."""
    tlogs = tmp_path / "gcs-data" / "tlogs"
    tlogs.mkdir(parents=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(tlogs)], capture_output=True, text=True)
    # The suite runs as root (CI and the developers' machines): a failed mount is a failure, not a skip.
    assert r.returncode == 0, f"cannot mount a tmpfs for the full-disk test: {r.stderr.strip()}"
    try:
        ballast = tlogs / "ballast"
        with open(ballast, "wb") as f:
            f.write(b"\0" * ((1 << 20) - (48 << 10)))
        yield tlogs, ballast
    finally:
        subprocess.run(["umount", "-l", str(tlogs)], check=True)


def test_on_a_full_disk_the_tlog_keeps_every_whole_record_the_daemon_routes_and_the_log_goes_on_in_a_new_part(
        start_gcs, gcs_client, small_disk, tmp_path):
    tlogs, ballast = small_disk
    g = start_gcs(data_dir=tmp_path / "gcs-data")
    g.wait_line(r"gcs: telemetry log write failed: .*No space left on device", 30, since=0)
    # Retries come every second; a new part that takes nothing is removed: none is left behind.
    time.sleep(2.5)
    names = [p.name for p in tlogs.glob("*.tlog")]
    assert len(names) == 1, f"parts: {names}"
    first = names[0]
    snapshot = (tlogs / first).read_bytes()
    # The part holds the session from its start, whole: nothing written was cut or written over.
    records = whole_records(tlogs / first)
    assert records[0][0] / 1e6 - g.started_at < 2, "the start of the session is gone from its first part"
    assert set_of_steps(attitude_times([tlogs / first])) == {10}
    assert_routing(g, gcs_client)
    state = g.wait_until("the error in /api/v1/link", lambda: (s := tlog_state(g))["write_errors"] and s, 3)
    assert "No space left on device" in state["last_error"], state
    assert state["file"] is None and state["records_pending"] > 0 and state["records_lost"] == 0, state
    # Room again: the log goes on in the next part, with the records that waited.
    ballast.unlink()
    resumed = g.wait_line(r"gcs: telemetry log goes on in (\S+\.tlog)", 5).match[1]
    assert resumed == first.replace(".tlog", "-1.tlog"), resumed
    state = tlog_state(g)
    assert state["file"] == resumed and state["records_lost"] == 0, state
    time.sleep(1.2)  # a little more in the new part
    g.stop()
    assert (tlogs / first).read_bytes() == snapshot, "the first part was written again"
    parts = [tlogs / first, tlogs / resumed]
    assert sorted(p.name for p in tlogs.glob("*.tlog")) == sorted(p.name for p in parts)
    for p in parts:
        whole_records(p)
    steps = set_of_steps(attitude_times(parts))
    assert steps == {10}, f"ATTITUDE lost across the full disk: steps of {sorted(steps)} ms"


def set_of_steps(times):
    return {b - a for a, b in zip(times, times[1:])}


FSIZE_LIMIT = 32 << 10


def limit_file_size():
    # Ignored, SIGXFSZ makes a write past the limit fail with EFBIG instead of killing the process.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FSIZE_LIMIT, resource.RLIM_INFINITY))


def test_past_the_file_size_limit_every_part_is_whole_the_daemon_routes_and_nothing_is_lost(
        start_gcs, gcs_client, tmp_path):
    g = start_gcs(preexec_fn=limit_file_size)
    g.wait_line(r"gcs: telemetry log write failed: .*File too large", 30, since=0)
    assert_routing(g, gcs_client)
    tlogs = g.data_dir / "tlogs"
    # Each part stops at the limit; the next is a new file.
    g.wait_until("a third part", lambda: len(list(tlogs.glob("*.tlog"))) >= 3, 30, interval=0.5)
    state = g.wait_until("the error in /api/v1/link", lambda: (s := tlog_state(g))["write_errors"] and s, 3)
    assert "File too large" in state["last_error"] and state["records_lost"] == 0, state
    g.stop()
    parts = sorted(tlogs.glob("*.tlog"), key=lambda p: (len(p.name), p.name))  # s.tlog, s-1.tlog, ..., s-10.tlog
    for p in parts:
        assert 0 < p.stat().st_size <= FSIZE_LIMIT, (p.name, p.stat().st_size)
        whole_records(p)
    assert tlog_records(parts[0].read_bytes())[0][0] / 1e6 - g.started_at < 2, "the session's start is gone"
    steps = set_of_steps(attitude_times(parts))
    assert steps == {10}, f"ATTITUDE lost across the parts: steps of {sorted(steps)} ms"

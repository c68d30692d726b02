"""End-to-end tests of MAVLink 2 message signing against real peers:
pymavlink's signing (`setup_signing`) and MAVProxy's `signing` module, with
gcs started with `--signing-key` and fc-sitl given its key by SETUP_SIGNING
over its serial link (a socat pty pair). Fixtures are in conftest.py.

A signed pymavlink link here accepts only correctly signed frames (no
unsigned callback): every message it keeps passed pymavlink's own check."""

import hashlib
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import VEHICLE, GcsClient, Link
from pymavlink import mavutil  # MAVLink 2: conftest set MAVLINK20 before this import

mavlink = mavutil.mavlink
GCS_SYSTEM = 254
PASSPHRASE = "vetor-signing-passphrase"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # what MAVProxy's `signing setup` makes of it
OTHER_KEY = hashlib.sha256(b"someone else's passphrase").digest()
ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def signing_timestamp():
    """Now, in signing units: 10 us since 1 January 2015."""
    return int((time.time() - 1420070400) * 1e5)


def key_file(tmp_path, content=PASSPHRASE + "\n", mode=0o600, name="signing.key"):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    os.chmod(path, mode)
    return path


class SignedLink(Link):
    """A Link that signs what it sends with `key` on `link_id` and drops
    every frame not correctly signed with it."""

    def __init__(self, far, key, link_id, heartbeat=True, source_system=255):
        super().__init__(far, heartbeat=False, source_system=source_system)
        self.conn.setup_signing(key, sign_outgoing=True, link_id=link_id)
        if heartbeat:
            self._beat = threading.Thread(target=self._heartbeats, daemon=True)
            self._beat.start()

    @property
    def signing(self):
        return self.conn.mav.signing


def endpoint(gcs, index):
    """The /api/v1/link counters of udpin endpoint `index` (0 is the first client's)."""
    eps = gcs.get("/link")["endpoints"]
    ep = eps[index + 1]
    assert ep["name"] == f"udpin:127.0.0.1:{gcs.udpin_ports[index]}", eps
    return ep


def heartbeats_from(link, system, since=0):
    return [m for m in link.received[since:] if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == system]


def arm_command(link):
    return link.mav.command_long_encode(*VEHICLE, ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def is_armed(link, seconds=1.2):
    """Whether the vehicle's latest HEARTBEAT says armed, after `seconds` more of listening."""
    mark = link.mark()
    link.pump(seconds)
    beats = link.messages("HEARTBEAT", since=mark)
    assert beats, "no vehicle HEARTBEAT heard"
    return bool(beats[-1].base_mode & ARMED)


def signed_gcs(start_gcs, tmp_path, **kw):
    return start_gcs(extra_args=["--signing-key", str(key_file(tmp_path))], **kw)


# --- gcs --signing-key ---------------------------------------------------------------------

def test_a_signed_client_hears_the_vehicle_and_the_station_signed_and_its_commands_reach_the_vehicle(
        start_gcs, tmp_path):
    g = signed_gcs(start_gcs, tmp_path)  # its built-in vehicle gets the key in process
    link = SignedLink(GcsClient(g), KEY, link_id=7)
    link.wait_until_talking()
    link.pump(1.5)
    assert link.messages("ATTITUDE"), "no vehicle ATTITUDE passed pymavlink's signature check"
    assert heartbeats_from(link, GCS_SYSTEM), "no station HEARTBEAT passed pymavlink's signature check"
    assert all(m._signed for m in link.received), [m for m in link.received if not m._signed][:3]
    assert link.signing.goodsig_count > 100 and link.signing.badsig_count == 0, vars(link.signing)
    # An unknown command is answered UNSUPPORTED: the vehicle took the client's signed frame.
    ack = link.command(31000)
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED and ack._signed
    ep = endpoint(g, 0)
    assert ep["rx_frames"] > 0 and (ep["unsigned"], ep["bad_signature"], ep["replayed"]) == (0, 0, 0), ep
    assert g.get("/link")["signing"] is True


def test_forwarded_frames_keep_their_senders_signature(start_gcs, tmp_path):
    g = signed_gcs(start_gcs, tmp_path, clients=2)
    a = SignedLink(GcsClient(g, 0), KEY, link_id=11, source_system=200)
    b = SignedLink(GcsClient(g, 1), KEY, link_id=12)
    b.wait_until_talking()
    a.pump(1.5)
    b.pump(0.2)
    from_a = heartbeats_from(b, 200)
    assert from_a, "B never got A's heartbeats"
    # Not re-signed by the station: A's link id, A's timestamps.
    assert {m.get_link_id() for m in from_a} == {11}, {m.get_link_id() for m in from_a}
    assert {m.get_link_id() for m in heartbeats_from(b, GCS_SYSTEM)} == {0}


def test_unsigned_badly_signed_and_replayed_frames_are_dropped_and_counted_per_endpoint(start_gcs, tmp_path):
    g = signed_gcs(start_gcs, tmp_path, clients=3)
    watcher = SignedLink(GcsClient(g, 0), KEY, link_id=1, heartbeat=False)
    watcher.wait_until_talking()
    plain = Link(GcsClient(g, 1), heartbeat=False, source_system=200)
    stranger = SignedLink(GcsClient(g, 2), OTHER_KEY, link_id=2, heartbeat=False, source_system=201)
    try:
        mark = watcher.mark()
        for _ in range(5):
            for link in (plain, stranger):
                link.send(link.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        plain.send(arm_command(plain))
        stranger.send(arm_command(stranger))
        counts = g.wait_until("the refusals counted", lambda: (
            (u := endpoint(g, 1))["unsigned"] >= 6 and (b := endpoint(g, 2))["bad_signature"] >= 6 and (u, b)), 3)
        unsigned, bad = counts
        assert (unsigned["unsigned"], unsigned["bad_signature"], unsigned["replayed"]) == (6, 0, 0), unsigned
        assert (bad["unsigned"], bad["bad_signature"], bad["replayed"]) == (0, 6, 0), bad
        watcher.pump(1.0)
        assert not heartbeats_from(watcher, 200, mark) and not heartbeats_from(watcher, 201, mark), \
            "a refused frame was forwarded"
        assert not g.get("/vehicle")["armed"], "an unsigned or badly signed ARM armed the vehicle"

        # A correctly signed frame sent twice: the copy is a replay.
        frame = watcher.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0) \
            .pack(watcher.mav)
        before = endpoint(g, 0)
        watcher.send_raw(frame)
        watcher.send_raw(frame)
        ep = g.wait_until("the replay counted", lambda: (e := endpoint(g, 0))["replayed"] >= 1 and e, 3)
        assert ep["rx_frames"] - before["rx_frames"] >= 2 and ep["replayed"] == 1, (before, ep)
        assert (ep["unsigned"], ep["bad_signature"]) == (0, 0), ep
    finally:
        plain.close()
        stranger.close()
        watcher.close()


def test_the_station_logs_signed_traffic_without_signatures_and_never_forwards_or_logs_setup_signing(
        start_gcs, tmp_path):
    g = signed_gcs(start_gcs, tmp_path)
    link = SignedLink(GcsClient(g), KEY, link_id=3)
    link.wait_until_talking()
    secret = bytes(range(100, 132))
    link.mav.setup_signing_send(*VEHICLE, list(secret), signing_timestamp())
    g.wait_until("SETUP_SIGNING counted", lambda: endpoint(g, 0)["setup_signing_dropped"] == 1, 3)
    g.wait_line(r"SETUP_SIGNING from system 255 .* not forwarded", since=0)
    link.pump(1.0)
    g.stop()
    data = g.tlog_path().read_bytes()
    assert secret not in data, "the secret reached the telemetry log"
    log = mavutil.mavlink_connection(str(g.tlog_path()))
    names, flags = set(), set()
    while (m := log.recv_match()) is not None:
        if m.get_type() != "BAD_DATA":
            names.add(m.get_type())
            flags.add(m.get_header().incompat_flags)
    log.close()
    assert {"HEARTBEAT", "ATTITUDE"} <= names and "SETUP_SIGNING" not in names, names
    assert flags == {0}, f"signed frames in the log: incompatibility flags {flags}"
    # The key on the vehicle is still the station's: it still signs with it.
    assert link.signing.badsig_count == 0


@pytest.mark.parametrize("content, mode, says", [
    ("short\n", 0o600, "at least 8"),
    ("", 0o600, "empty file"),
    (PASSPHRASE, 0o644, "chmod 600"),
    ("two words", 0o600, "without spaces"),
])
def test_a_key_file_that_is_short_empty_public_or_not_a_passphrase_stops_the_station(
        gcs_exe, tmp_path, content, mode, says):
    path = key_file(tmp_path, content, mode)
    out = subprocess.run([gcs_exe, "--data-dir", str(tmp_path / "d"), "--http", "127.0.0.1:0", "--no-default-endpoints",
                          "--signing-key", str(path)], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                         timeout=10)
    assert out.returncode != 0 and says in out.stderr and str(path) in out.stderr, (out.returncode, out.stderr)


def test_raw_and_hex_key_files_give_the_same_key_as_the_passphrase(start_gcs, tmp_path):
    for i, content in enumerate([KEY, KEY.hex() + "\n"]):
        path = key_file(tmp_path, content, name=f"key{i}")
        g = start_gcs(extra_args=["--signing-key", str(path)])
        link = SignedLink(GcsClient(g), KEY, link_id=5)
        link.wait_until_talking()  # the vehicle's HEARTBEAT, signed with KEY
        assert link.signing.goodsig_count > 0 and link.signing.badsig_count == 0, vars(link.signing)
        link.close()
        g.stop()


# --- MAVProxy ------------------------------------------------------------------------------

class Mavproxy:
    """mavproxy.py on `master`, reading commands from its standard input;
    HOME is the test's directory, so ~/.mavproxy/signing.keys is the test's."""

    def __init__(self, tmp_path, master, extra=()):
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(sys.executable).with_name("mavproxy.py")), f"--master={master}",
             f"--state-basedir={tmp_path}", "--logfile=mavproxy/mav.tlog", *extra],
            cwd=tmp_path, env={**os.environ, "HOME": str(tmp_path), "PYTHONUNBUFFERED": "1"},
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        self.lines, self.output = queue.Queue(), []
        threading.Thread(target=lambda: [self.lines.put(line.rstrip()) for line in self.proc.stdout],
                         daemon=True).start()

    def send(self, command):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_line(self, pattern, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.output.append(line)
            if m := re.search(pattern, line):
                return m
        raise AssertionError(f"MAVProxy printed no line matching {pattern!r} within {timeout} s:\n"
                             + "\n".join(self.output[-30:]))

    def stop(self):
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.proc.pid, sig)
                self.proc.wait(5)
                return
            except ProcessLookupError:
                return
            except subprocess.TimeoutExpired:
                pass


def test_mavproxy_with_the_passphrase_in_signing_keys_talks_through_the_signing_station_and_arms(
        start_gcs, tmp_path):
    g = signed_gcs(start_gcs, tmp_path)
    master = f"udpout:127.0.0.1:{g.udpin_ports[0]}"
    (tmp_path / ".mavproxy").mkdir()
    (tmp_path / ".mavproxy" / "signing.keys").write_text(f"{master} {PASSPHRASE}\n")
    mp = Mavproxy(tmp_path, master)
    try:
        mp.wait_line(r"Detected vehicle 1:1", 40)  # MAVProxy's start-up is slow on a busy machine
        deadline = time.monotonic() + 15
        while not g.get("/vehicle")["armed"]:
            assert time.monotonic() < deadline, "MAVProxy's signed ARM never armed the vehicle:\n" \
                + "\n".join(mp.output[-20:])
            mp.send("arm throttle")
            time.sleep(1.0)  # arming waits for the estimator's alignment
        ep = endpoint(g, 0)
        assert ep["rx_frames"] > 0 and ep["bad_signature"] == 0 and ep["replayed"] == 0, ep
    finally:
        mp.stop()


# --- the vehicle ---------------------------------------------------------------------------

def serial_link(path):
    """A pymavlink ground station on the vehicle's serial link."""
    return mavutil.mavlink_connection(str(path), baud=115200, source_system=255, source_component=190)


def setup_signing_over_serial(socat, key, timestamp=None):
    conn = serial_link(socat.b)
    try:
        conn.mav.setup_signing_send(*VEHICLE, list(key), signing_timestamp() if timestamp is None else timestamp)
        time.sleep(0.3)  # the pty delivers it within a sample
    finally:
        conn.close()


def arm_refused_then_accepted(sitl):
    """An unsigned ARM over UDP leaves the vehicle disarmed and unanswered;
    a signed one arms it."""
    plain = Link(sitl)  # unsigned, with unsigned heartbeats; it still reads signed frames
    signed = SignedLink(sitl, KEY, link_id=4)
    try:
        signed.wait_until_talking()
        assert signed.messages("HEARTBEAT") and all(m._signed for m in signed.received)
        mark = plain.mark()
        for _ in range(3):
            plain.send(arm_command(plain))
            plain.pump(0.5)
        assert not plain.messages("COMMAND_ACK", since=mark), "the vehicle answered an unsigned ARM"
        assert not is_armed(signed), "an unsigned ARM armed the vehicle"
        signed.arm()
        assert is_armed(signed)
        signed.command(ARM_DISARM, 0, 21196)
    finally:
        plain.close()
        signed.close()


def test_setup_signing_over_serial_is_kept_across_a_restart_and_then_only_signed_commands_are_obeyed(
        socat, serial_sitl):
    link = Link(serial_sitl)
    link.wait_until_talking()
    assert not any(m.get_signed() for m in link.received), "signing before any key was set"
    link.close()
    setup_signing_over_serial(socat, KEY)
    arm_refused_then_accepted(serial_sitl)

    serial_sitl.stop()
    serial_sitl.start()
    arm_refused_then_accepted(serial_sitl)  # the key came back from the parameter file


def test_setup_signing_over_udp_is_ignored_and_a_zero_key_over_serial_turns_signing_off(socat, serial_sitl):
    udp = Link(serial_sitl)
    udp.wait_until_talking()
    udp.send(udp.mav.setup_signing_encode(*VEHICLE, list(KEY), signing_timestamp()))
    udp.pump(0.5)
    mark = udp.mark()
    udp.pump(1.5)  # heartbeats come at 1 Hz: a window this long holds at least one
    assert udp.messages("HEARTBEAT", since=mark) and not any(m.get_signed() for m in udp.received[mark:]), \
        "a key sent over UDP was taken"
    udp.arm()  # unsigned commands still work
    udp.command(ARM_DISARM, 0, 21196)
    udp.close()

    setup_signing_over_serial(socat, KEY)
    signed = SignedLink(serial_sitl, KEY, link_id=9)
    signed.wait_until_talking()
    signed.close()
    setup_signing_over_serial(socat, bytes(32), timestamp=0)  # the specification's "disable signing"
    plain = Link(serial_sitl)
    plain.wait_until_talking()
    mark = plain.mark()
    plain.pump(1.5)
    assert plain.messages("HEARTBEAT", since=mark) and not any(m.get_signed() for m in plain.received[mark:])
    plain.arm()
    plain.close()


def test_a_replayed_signed_arm_is_refused(socat, serial_sitl):
    setup_signing_over_serial(socat, KEY)
    signed = SignedLink(serial_sitl, KEY, link_id=6)
    try:
        signed.wait_until_talking()
        signed.arm()
        frame = signed.mav.command_long_encode(*VEHICLE, ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0).pack(signed.mav)
        signed.send_raw(frame)
        signed.wait_armed(False)
        signed.arm()
        mark = signed.mark()
        signed.send_raw(frame)  # the captured disarm again
        signed.pump(1.0)
        assert not signed.messages("COMMAND_ACK", since=mark), "the vehicle answered a replayed frame"
        assert is_armed(signed), "a replayed DISARM disarmed the vehicle"
    finally:
        signed.close()


def test_mavproxy_signing_setup_over_serial_sets_the_key_and_then_arms_the_vehicle(socat, serial_sitl, tmp_path):
    mp = Mavproxy(tmp_path, f"{socat.b},115200")
    watcher = None
    try:
        mp.wait_line(r"Detected vehicle 1:1", 40)
        mp.send(f"signing setup {PASSPHRASE}")
        mp.wait_line(r"Setup signing key", 10)
        watcher = SignedLink(serial_sitl, KEY, link_id=8)
        watcher.wait_until_talking(15)  # the vehicle now signs with MAVProxy's key (MAVProxy is slow when busy)
        deadline = time.monotonic() + 30
        # A 1 Hz HEARTBEAT always falls in a 1.5 s window; 1.0 s could miss it.
        while not is_armed(watcher, 1.5):
            assert time.monotonic() < deadline, "MAVProxy never armed the vehicle:\n" + "\n".join(mp.output[-20:])
            mp.send("arm throttle")
    finally:
        mp.stop()
        if watcher:
            watcher.close()

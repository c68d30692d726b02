"""Faults on a real link (issue 11, item 7): fc-sitl and its clients talk
through a UDP relay with 20 % loss, 5 % duplicates, 10 % reordering, 1 %
corruption and 50 +- 20 ms delay, or through a corrupting serial relay
between two socat pty pairs (faultlink.py). A parameter set through gcs
converges to the value asked for and no other value is ever applied, arm
and kill get through, telemetry continues, and when the link dies (100 %
loss) the failsafe acts on time on the vehicle's clock, levels, descends and
disarms.

A second, clean pymavlink connection goes straight to fc-sitl's own UDP port
(the "watcher"): it sees what the vehicle really did. It sends heartbeats as
MAV_TYPE_ONBOARD_CONTROLLER, which the vehicle does not count as a ground
station (fc/src/vehicle.rs counts only mav_type 6), so it never keeps the
link alive by itself. Rates and times are measured on the vehicle's clock
(ATTITUDE time_boot_ms); wall-clock bounds are only generous backstops.

Loopback only; every loop is bounded. Debian packages: socat. Environment:
FC_SITL and GCS, as for test_gcs.py.
"""

import json
import math
import os
import struct
import threading
import time
from types import SimpleNamespace

import pytest
import websocket  # websocket-client
from pymavlink import mavutil  # MAVLink 2: conftest set MAVLINK20 before this import

from conftest import Link, Sitl, Socat, fc_sitl_path
from faultlink import DOWN, UP, ByteImpairment, Impairment, SerialRelay, UdpRelay

mavlink = mavutil.mavlink
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
HOVER_THRUST = 0.2749
SEED = int(os.environ.get("FAULTS_SEED", "11"))


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


# --- the watcher: a clean connection straight to the vehicle ------------------------

class Watcher:
    """A pymavlink connection to fc-sitl's UDP port that receives in a
    background thread and keeps (monotonic time, message) of everything the
    vehicle sends. Its heartbeats (every 0.5 s, so that the vehicle keeps it
    as a client) say MAV_TYPE_ONBOARD_CONTROLLER: not a ground station."""

    def __init__(self, port, source_system=250, source_component=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system,
                                               source_component=source_component)
        self.mav = self.conn.mav
        self.received = []
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._rx, daemon=True),
                         threading.Thread(target=self._beat, daemon=True)]
        for t in self._threads:
            t.start()

    def _beat(self):
        while not self._stop.is_set():
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                                                0, 0, mavlink.MAV_STATE_ACTIVE))
            self._stop.wait(0.5)

    def _rx(self):
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):  # the socket closed at teardown
                return
            if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != 1:
                continue
            with self._cond:
                self.received.append((time.monotonic(), m))
                self._cond.notify_all()

    def close(self):
        self._stop.set()
        for t in self._threads:
            t.join(2)
        self.conn.close()

    def send(self, msg):
        with self._send_lock:
            self.mav.send(msg)

    def mark(self):
        with self._cond:
            return len(self.received)

    def entries(self, type=None, pred=lambda m: True, since=0):
        with self._cond:
            got = self.received[since:]
        return [(t, m) for t, m in got if (type is None or m.get_type() == type) and pred(m)]

    def messages(self, type, pred=lambda m: True, since=0):
        return [m for _, m in self.entries(type, pred, since)]

    def wait(self, type, pred=lambda m: True, timeout=3.0, since=None, what=""):
        """(index, monotonic time, message) of the first `type` matching `pred` after mark `since`."""
        i = self.mark() if since is None else since
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for k in range(i, len(self.received)):
                    t, m = self.received[k]
                    if m.get_type() == type and pred(m):
                        return k, t, m
                i = len(self.received)
                left = deadline - time.monotonic()
                if left <= 0:
                    texts = [m.text for _, m in self.received if m.get_type() == "STATUSTEXT"][-5:]
                    raise AssertionError(f"the watcher saw no {type} {what} within {timeout:.1f} s; "
                                         f"last STATUSTEXTs: {texts}")
                self._cond.wait(min(left, 0.1))

    def vehicle_ms_at(self, index):
        """The vehicle's clock at received message `index`: the stamp of the
        next ATTITUDE (a STATUSTEXT is queued in the same sample, before it)."""
        return self.wait("ATTITUDE", timeout=2.0, since=index, what=f"after message {index}")[2].time_boot_ms

    def param_read(self, name, tries=5):
        for _ in range(tries):
            mark = self.mark()
            self.send(self.mav.param_request_read_encode(1, 1, name.encode(), -1))
            try:
                return self.wait("PARAM_VALUE", lambda m: m.param_id == name, 1.0, mark)[2].param_value
            except AssertionError:
                pass
        raise AssertionError(f"the vehicle never answered a PARAM_REQUEST_READ of {name} on the clean link")

    def wait_armed(self, armed, timeout, since=None):
        return self.wait("HEARTBEAT", lambda hb: bool(hb.base_mode & ARMED) == armed, timeout, since,
                         what=f"with armed={armed}")


@pytest.fixture
def watcher(sitl):
    w = Watcher(sitl.port)
    try:
        w.wait("ATTITUDE", timeout=5)
        yield w
    finally:
        w.close()


# --- vehicle clock ---------------------------------------------------------------------

def unique_stamps(stamps):
    return sorted(set(stamps))


def rate_on_vehicle_clock(stamps, lo_ms, hi_ms):
    """Distinct ATTITUDE samples per second of vehicle time in [lo_ms, hi_ms]."""
    inside = [s for s in unique_stamps(stamps) if lo_ms <= s <= hi_ms]
    return len(inside) / ((hi_ms - lo_ms) / 1000.0), inside


def largest_gap_ms(stamps):
    s = unique_stamps(stamps)
    return max((b - a for a, b in zip(s, s[1:])), default=None)


def parse_datagram(data):
    """The MAVLink messages in one datagram (none if it was corrupted)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(data) or []
    except mavlink.MAVError:
        return []
    return [m for m in msgs if m.get_type() != "BAD_DATA"]


def vehicle_clock(relay):
    """A map monotonic time -> vehicle seconds, from the vehicle's ATTITUDE
    datagrams as they reached the relay. Each sample overestimates the delay
    of none and underestimates the clock by its own latency, so the largest
    offset in a window around the time asked for is the best estimate (good
    to about one 10 ms sample)."""
    samples = []
    for t, _, data in relay.log("arrivals", DOWN):
        for m in parse_datagram(data):
            if m.get_type() == "ATTITUDE":
                samples.append((t, m.time_boot_ms / 1000.0 - t))
    assert samples, "the relay saw no ATTITUDE from the vehicle"

    def at(t, window=0.5):
        near = [off for ts, off in samples if abs(ts - t) <= window]
        assert near, f"no ATTITUDE reached the relay within {window} s of the time asked for"
        return t + max(near)
    return at


# --- the daemon's telemetry stream ------------------------------------------------

class AttitudeStream:
    """gcs's /api/v1/stream WebSocket, filtered to ATTITUDE, read in a
    background thread: the time_boot_ms of every ATTITUDE it delivers."""

    def __init__(self, gcs):
        q = "filter=%5EATTITUDE%24"
        self.ws = websocket.create_connection(f"ws://127.0.0.1:{gcs.http_port}/api/v1/stream?{q}", timeout=0.5)
        self.stamps, self.lagged, self.errors = [], 0, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                raw = self.ws.recv()
            except websocket.WebSocketTimeoutException:
                continue
            except Exception as e:  # noqa: BLE001 (reported by the test)
                self.errors.append(repr(e))
                return
            msg = json.loads(raw)
            if "lagged" in msg:
                self.lagged += msg["lagged"]
            elif msg.get("name") == "ATTITUDE":
                self.stamps.append(msg["message"]["time_boot_ms"])

    def close(self):
        self._stop.set()
        self._thread.join(3)
        self.ws.close()


def telemetry_report(stream, watcher):
    """(gcs rate, clean rate, largest gap) over the vehicle time the stream covered."""
    assert not stream.errors, f"the WebSocket stream failed: {stream.errors}"
    assert len(stream.stamps) > 100, f"gcs delivered only {len(stream.stamps)} ATTITUDE"
    lo, hi = min(stream.stamps), max(stream.stamps)
    gcs_hz, inside = rate_on_vehicle_clock(stream.stamps, lo, hi)
    clean_hz, _ = rate_on_vehicle_clock([m.time_boot_ms for m in watcher.messages("ATTITUDE")], lo, hi)
    dups = len(stream.stamps) - len(set(stream.stamps))
    back = sum(1 for a, b in zip(stream.stamps, stream.stamps[1:]) if b < a)
    return SimpleNamespace(gcs_hz=gcs_hz, clean_hz=clean_hz, span_s=(hi - lo) / 1000, gap_ms=largest_gap_ms(inside),
                           duplicates=dups, backwards=back, lagged=stream.lagged)


# --- requests through gcs, retried as a user would ----------------------------------

def error_of(r):
    try:
        return r.json().get("error", "")
    except ValueError:
        return r.text


def put_param_until_confirmed(gcs, name, value, within_s=40.0):
    """PUT until the daemon confirms. A 504 (no confirmation after its 3
    tries) is retried; anything else is an answer the test judges."""
    answers = []
    deadline = time.monotonic() + within_s
    while True:
        r = gcs.request("PUT", f"/params/{name}", {"value": value}, timeout=15)
        answers.append((r.status, error_of(r) if r.status != 200 else r.json()))
        if r.status == 200:
            return answers
        assert r.status == 504, f"PUT {name}={value} answered {r} (answers so far {answers})"
        assert time.monotonic() < deadline, f"PUT {name}={value} never confirmed: {answers}"


def command_until(gcs, watcher, path, armed, within_s):
    """POST `path` (/arm, /disarm, /kill) until the vehicle's own HEARTBEAT
    (on the clean link) shows `armed`; returns the API's answers and the
    watcher's index of that heartbeat, and the vehicle time from the first
    POST to the vehicle's first ACCEPTED ack."""
    answers = []
    deadline = time.monotonic() + within_s
    first = watcher.mark()
    first_ms = watcher.messages("ATTITUDE")[-1].time_boot_ms
    while True:
        mark = watcher.mark()
        r = gcs.request("POST", path, timeout=15)
        # What the vehicle answered, seen on the clean link (it sends every ack to every client).
        acks = [mavlink.enums["MAV_RESULT"][m.result].name.removeprefix("MAV_RESULT_")
                for m in watcher.messages("COMMAND_ACK", lambda m: m.command == 400, since=mark)]
        answers.append((r.status, error_of(r) if r.status != 200 else "accepted", f"vehicle acks {acks}"))
        assert r.status in (200, 409, 504), f"POST {path}: {r}"
        try:
            k, _, _ = watcher.wait_armed(armed, 2.5, since=mark)  # heartbeats come at 1 Hz
            a, _, _ = watcher.wait("COMMAND_ACK", lambda m: m.command == 400 and m.result == 0, 0, since=first)
            return answers, k, watcher.vehicle_ms_at(a) - first_ms
        except AssertionError:
            pass
        assert time.monotonic() < deadline, f"POST {path} never took effect: answers {answers}"
        time.sleep(0.25)  # e.g. the estimator still aligning: nothing to wait on


def start_gcs_behind(start_gcs, link):
    g = start_gcs(link=link, wait_vehicle=False)
    g.wait_vehicle(timeout=45)  # the parameter download goes through the faults too
    return g


def param_session(gcs, watcher, name, new):
    """PUT `name`=`new` through gcs; returns (old, the PUT's answers). Checks
    convergence: the daemon's cache and the vehicle itself (clean link)."""
    old = watcher.param_read(name)
    # Its answer goes to every client of the vehicle, the relay too: let it
    # land before the PUT (one in flight is taken for the PUT's answer: see
    # the test of a foreign PARAM_VALUE below).
    time.sleep(0.5)
    mark = watcher.mark()
    started = time.monotonic()
    answers = put_param_until_confirmed(gcs, name, new)
    put_s = time.monotonic() - started
    gcs.wait_until(f"the daemon's cache showing {name}={new}", lambda: gcs.get(f"/params/{name}")["value"] == f32(new), 5)
    assert watcher.param_read(name) == f32(new), "the vehicle does not hold the value the daemon confirmed"
    time.sleep(0.5)  # anything still in flight in the relay arrives (50 +- 20 ms, 150 ms held back)
    applied = [m.param_value for m in watcher.messages("PARAM_VALUE", lambda m: m.param_id == name, since=mark)]
    assert applied and set(applied) <= {f32(old), f32(new)}, \
        f"the vehicle reported {name} values {applied}: only {old} (before) and {new} (asked) may appear"
    assert applied[-1] == f32(new), f"the vehicle's last {name} is {applied[-1]}, {new} was asked: {applied}"
    # Once the new value is applied, the old one never comes back.
    first_new = applied.index(f32(new))
    assert all(v == f32(new) for v in applied[first_new:]), f"{name} went back to {old} after {new}: {applied}"
    assert gcs.get(f"/params/{name}")["value"] == f32(new)
    return old, answers, put_s


def arm_and_kill(gcs, watcher, stop_path):
    arm_answers, k_armed, arm_ms = command_until(gcs, watcher, "/arm", True, 30)
    gcs.wait_until("the daemon showing armed", lambda: gcs.get("/vehicle")["armed"], 5)
    stop_answers, k_disarmed, stop_ms = command_until(gcs, watcher, stop_path, False, 20)
    gcs.wait_until("the daemon showing disarmed", lambda: not gcs.get("/vehicle")["armed"], 5)
    return SimpleNamespace(arm=arm_answers, stop=stop_answers, arm_ms=arm_ms, stop_ms=stop_ms,
                           armed_ms=watcher.vehicle_ms_at(k_armed), disarmed_ms=watcher.vehicle_ms_at(k_disarmed))


# --- over the impaired UDP link ------------------------------------------------------

@pytest.mark.timeout(180)
def test_through_loss_duplicates_reordering_corruption_and_delay_a_parameter_converges_arm_and_kill_get_through_and_telemetry_continues(
        sitl, watcher, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), Impairment.netem(), seed=SEED).start()
    stream = None
    try:
        g = start_gcs_behind(start_gcs, f"udp:127.0.0.1:{relay.port}")
        stream = AttitudeStream(g)
        old, put_answers, put_s = param_session(g, watcher, "PP_OMEGA_N", 12.5)
        cmds = arm_and_kill(g, watcher, "/kill")
        time.sleep(2.0)  # telemetry keeps coming after the commands
        stream.close()
        tel = telemetry_report(stream, watcher)
        stream = None
        link = g.get("/link")
        counters = relay.stats()
    finally:
        if stream:
            stream.close()
        relay.stop()
    print(f"\nUDP faults (seed {SEED}): relay {counters}\n  PUT answers {put_answers} in {put_s:.2f} s\n"
          f"  arm answers {cmds.arm} (accepted {cmds.arm_ms} ms of vehicle time after the first POST), "
          f"kill answers {cmds.stop} ({cmds.stop_ms} ms)\n"
          f"  ATTITUDE at gcs {tel.gcs_hz:.1f} Hz vs {tel.clean_hz:.1f} Hz clean over {tel.span_s:.1f} s of vehicle time "
          f"({tel.gcs_hz / tel.clean_hz:.0%}); largest gap {tel.gap_ms} ms; duplicates {tel.duplicates}, "
          f"out of order {tel.backwards}, lagged {tel.lagged}\n"
          f"  gcs link: crc_errors {link['crc_errors']}, sequence_gaps {link['sequence_gaps']}")
    # The relay really did what it is for.
    for d in (UP, DOWN):
        assert counters[d]["dropped"] > 0 and counters[d]["delivered"] > 0, counters
    assert counters[DOWN]["duplicated"] > 0 and counters[DOWN]["reordered"] > 0, counters
    assert counters[UP]["corrupted"] + counters[DOWN]["corrupted"] > 0, counters
    assert link["crc_errors"] > 0, f"gcs saw no corrupted frame: {link}"
    # Telemetry continued at about the share the link lets through (80 %).
    assert 95 <= tel.clean_hz <= 101, f"the vehicle itself streamed ATTITUDE at {tel.clean_hz:.1f} Hz"
    assert tel.gcs_hz >= 0.6 * tel.clean_hz, f"ATTITUDE at gcs {tel.gcs_hz:.1f} Hz of {tel.clean_hz:.1f}"
    assert tel.gcs_hz <= tel.clean_hz * 1.001, "gcs delivered ATTITUDE samples the vehicle never sent"
    assert tel.gap_ms <= 500, f"ATTITUDE stopped for {tel.gap_ms} ms of vehicle time at gcs"
    assert cmds.disarmed_ms > cmds.armed_ms
    assert cmds.arm_ms <= 10_000 and cmds.stop_ms <= 10_000, f"arm {cmds.arm_ms} ms, kill {cmds.stop_ms} ms"


# --- over the corrupting serial relay -------------------------------------------------

@pytest.fixture
def serial_chain(tmp_path):
    """gcs's pty pair and the vehicle's, joined by a corrupting SerialRelay;
    fc-sitl on the vehicle's pair (and its UDP port for the watcher)."""
    (tmp_path / "gcs-side").mkdir()
    (tmp_path / "vehicle-side").mkdir()
    gcs_pair, vehicle_pair = Socat(tmp_path / "gcs-side"), Socat(tmp_path / "vehicle-side")
    gcs_pair.start()
    vehicle_pair.start()
    relay = SerialRelay(gcs_pair.b, vehicle_pair.b, ByteImpairment.noisy(), seed=SEED).start()
    vehicle = Sitl(fc_sitl_path(), tmp_path, extra_args=["--mavlink", f"serial:{vehicle_pair.a}:115200"])
    vehicle.start()
    try:
        yield SimpleNamespace(sitl=vehicle, relay=relay, gcs_tty=gcs_pair.a)
    finally:
        state = vehicle.state()
        vehicle.stop()
        relay.stop()
        gcs_pair.stop()
        vehicle_pair.stop()
        print(f"fc-sitl was {state} at teardown; log {vehicle.log_path}:\n{vehicle.log_tail()}")


@pytest.mark.timeout(180)
def test_over_a_corrupting_serial_relay_a_parameter_converges_arm_and_disarm_get_through_and_telemetry_continues(
        serial_chain, start_gcs):
    w = Watcher(serial_chain.sitl.port)
    stream = None
    try:
        w.wait("ATTITUDE", timeout=5)
        g = start_gcs_behind(start_gcs, f"serial:{serial_chain.gcs_tty}:115200")
        stream = AttitudeStream(g)
        # The up direction carries only a few hundred bytes: besides its random
        # faults, the first PARAM_SET of the PUT is hit for sure (the daemon retries).
        serial_chain.relay.corrupt_next(UP, has("PARAM_SET"))
        old, put_answers, put_s = param_session(g, w, "PP_OMEGA_N", 12.5)
        cmds = arm_and_kill(g, w, "/disarm")
        time.sleep(2.0)
        stream.close()
        tel = telemetry_report(stream, w)
        stream = None
        link = g.get("/link")
        counters = serial_chain.relay.stats()
    finally:
        if stream:
            stream.close()
        w.close()
    print(f"\nserial faults (seed {SEED}): relay {counters}\n  PUT answers {put_answers} in {put_s:.2f} s\n"
          f"  arm answers {cmds.arm} (accepted {cmds.arm_ms} ms of vehicle time after the first POST), "
          f"disarm answers {cmds.stop} ({cmds.stop_ms} ms)\n"
          f"  ATTITUDE at gcs {tel.gcs_hz:.1f} Hz vs {tel.clean_hz:.1f} Hz clean over {tel.span_s:.1f} s of vehicle time "
          f"({tel.gcs_hz / tel.clean_hz:.0%}); largest gap {tel.gap_ms} ms; duplicates {tel.duplicates}, "
          f"out of order {tel.backwards}, lagged {tel.lagged}\n"
          f"  gcs link: crc_errors {link['crc_errors']}, sequence_gaps {link['sequence_gaps']}")
    down = counters[DOWN]
    assert down["bytes_out"] > 0 and down["corrupted"] > 0 and down["dropped"] > 0 and down["inserted"] > 0, counters
    assert counters[UP]["corrupted"] > 0 and counters[UP]["bytes_out"] > 0, counters
    assert put_s >= 1.0, f"the PUT took {put_s:.2f} s: the corrupted PARAM_SET cannot have been retried"
    assert link["crc_errors"] > 0, f"gcs saw no corrupted frame: {link}"
    assert 95 <= tel.clean_hz <= 101, f"the vehicle itself streamed ATTITUDE at {tel.clean_hz:.1f} Hz"
    assert tel.gcs_hz >= 0.6 * tel.clean_hz, f"ATTITUDE at gcs {tel.gcs_hz:.1f} Hz of {tel.clean_hz:.1f}"
    assert tel.gcs_hz <= tel.clean_hz * 1.001, "gcs delivered ATTITUDE samples the vehicle never sent"
    assert tel.gap_ms <= 500, f"ATTITUDE stopped for {tel.gap_ms} ms of vehicle time at gcs"


# --- the link dies: 100 % loss ----------------------------------------------------------

class SetpointStream:
    """SET_ATTITUDE_TARGET at 20 Hz from a client, with what to ask changeable."""

    def __init__(self, link, roll_deg, thrust):
        self.link, self.roll_deg, self.thrust = link, roll_deg, thrust
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            r = math.radians(self.roll_deg) / 2
            q = [math.cos(r), math.sin(r), 0.0, 0.0]
            self.link.send(self.link.mav.set_attitude_target_encode(0, 1, 1, 0x07, q, 0, 0, 0, self.thrust))
            self._stop.wait(0.05)

    def close(self):
        self._stop.set()
        self._thread.join(2)


def delivered(relay, direction, pred):
    """Monotonic times of the delivered datagrams holding a message matching `pred`."""
    return [t for t, _, data in relay.log("deliveries", direction) if any(pred(m) for m in parse_datagram(data))]


def wait_vehicle_ms(watcher, ms, timeout):
    watcher.wait("ATTITUDE", lambda m: m.time_boot_ms >= ms, timeout, since=0, what=f"at {ms} ms")


@pytest.mark.timeout(150)
@pytest.mark.parametrize("setpoints_from", ["ground", "companion"])
def test_when_the_link_dies_the_failsafe_acts_on_time_on_the_vehicle_clock_levels_descends_and_disarms(
        sitl, watcher, param_table, setpoints_from):
    """The ground station (pymavlink, GCS heartbeats, behind the impaired
    relay) arms the vehicle; the setpoints come from it too ("ground": the
    link's death ends heartbeats and setpoints together, the earlier timeout
    acts), or from an onboard companion straight on the vehicle's port
    ("companion": only the ground station's heartbeats stop, so
    FS_GCS_TIMEOUT acts although setpoints keep coming)."""
    p = {n: watcher.param_read(n) for n in ("FS_GCS_TIMEOUT", "FS_GCS_ENABLE", "FS_DESC_THR", "FS_DESC_TIME",
                                            "THR_HOVER")}
    # The offboard-setpoint timeout, where the vehicle has one (being added).
    if "COM_OF_LOSS_T" in param_table:
        p["COM_OF_LOSS_T"] = watcher.param_read("COM_OF_LOSS_T")
    assert p["FS_GCS_ENABLE"] == 1, p
    relay = UdpRelay(("127.0.0.1", sitl.port), Impairment.netem(), seed=SEED).start()
    client = Link(SimpleNamespace(port=relay.port, state=sitl.state))  # GCS heartbeats every 0.5 s, through the relay
    companion = Watcher(sitl.port, source_system=251) if setpoints_from == "companion" else None
    setpoints = None
    try:
        # Arm through the relay, retrying as the estimator aligns and as commands or acks are lost.
        deadline = time.monotonic() + 30
        while True:
            mark = watcher.mark()
            client.send(client.mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                       1, 0, 0, 0, 0, 0, 0))
            try:
                watcher.wait_armed(True, 1.5, since=mark)
                break
            except AssertionError:
                assert time.monotonic() < deadline, "never armed through the relay"
        # Fly on the client's setpoints: climb, then hover banked 5 deg (so that levelling shows).
        setpoints = SetpointStream(companion or client, roll_deg=5.0, thrust=0.33)
        _, _, m = watcher.wait("ATTITUDE_TARGET", lambda m: abs(m.thrust - 0.33) < 1e-3, 5, what="showing 0.33")
        t_climb = watcher.messages("ATTITUDE")[-1].time_boot_ms
        wait_vehicle_ms(watcher, t_climb + 1500, 10)
        setpoints.thrust = p["THR_HOVER"]
        wait_vehicle_ms(watcher, t_climb + 3000, 10)
        banked = watcher.messages("ATTITUDE")[-1]
        assert abs(math.degrees(banked.roll) - 5) < 1.5, f"not flying banked 5 deg: roll {math.degrees(banked.roll):.2f}"

        # The link dies; the client goes on sending into it.
        mark_loss = watcher.mark()
        t_loss = time.monotonic()
        relay.set_loss(1.0)
        longest = max(p["FS_GCS_TIMEOUT"], p.get("COM_OF_LOSS_T", 0))
        k_fs, _, fs = watcher.wait("STATUSTEXT", lambda m: "Failsafe" in m.text, 3 * longest + 10, since=mark_loss,
                                   what='with "Failsafe"')
        fs_ms = watcher.vehicle_ms_at(k_fs)
        k_off, _, _ = watcher.wait_armed(False, p["FS_DESC_TIME"] * 3 + 10, since=k_fs)
        # The heartbeat shows it within 1 s; the vehicle's STATUSTEXT says when, to the sample.
        told = [k for k, (_, m) in enumerate(watcher.entries(), 0)
                if k > k_fs and m.get_type() == "STATUSTEXT" and "isarm" in m.text]
        disarm_ms = min([watcher.vehicle_ms_at(k_off)] + [watcher.vehicle_ms_at(k) for k in told[:1]])
        off_texts = [m.text for m in watcher.messages("STATUSTEXT", since=k_fs)]
        after = watcher.entries(since=k_fs)
    finally:
        if setpoints:
            setpoints.close()
        if companion:
            companion.close()
        client.close()
        relay.stop()
    counters = relay.stats()

    # When the vehicle last heard the ground station, on its own clock.
    clock = vehicle_clock(relay)
    hb = delivered(relay, UP, lambda m: m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_GCS)
    sp = delivered(relay, UP, lambda m: m.get_type() == "SET_ATTITUDE_TARGET")
    assert hb, "the relay delivered no heartbeat"
    assert bool(sp) == (setpoints_from == "ground"), f"{len(sp)} setpoints went through the relay"
    expected = {"FS_GCS_TIMEOUT": clock(hb[-1]) + p["FS_GCS_TIMEOUT"]}
    if "COM_OF_LOSS_T" in p and sp:
        expected["COM_OF_LOSS_T"] = clock(sp[-1]) + p["COM_OF_LOSS_T"]
    which = min(expected, key=expected.get)
    due = expected[which]
    late = fs_ms / 1000 - due
    print(f"\n100 % loss, setpoints from the {setpoints_from} (seed {SEED}): parameters {p}\n  relay {counters}\n"
          f"  last GCS heartbeat delivered {t_loss - hb[-1]:.3f} s before the loss, "
          f"last setpoint {f'{t_loss - sp[-1]:.3f} s' if sp else 'never (companion)'};"
          f" failsafe '{fs.text}' at {fs_ms} ms = {late * 1000:+.0f} ms after {which} ran out\n"
          f"  disarmed at {disarm_ms} ms, {(disarm_ms - fs_ms) / 1000:.2f} s after the failsafe; texts {off_texts}")
    # The relay dropped everything after the loss, and the client kept sending into it.
    late_up = [t for t, _, _ in relay.log("deliveries", UP) if t > t_loss + 0.3]
    assert not late_up, f"the relay delivered {len(late_up)} datagrams after the loss"
    assert [t for t, _, _ in relay.log("arrivals", UP) if t > t_loss + 1], "the client stopped sending"
    assert counters[UP]["dropped"] > 0 and counters[DOWN]["dropped"] > 0
    # No failsafe before the loss; then on time: not before the timeout, at most 0.5 s after it.
    before = [m.text for _, m in watcher.entries()[:mark_loss] if m.get_type() == "STATUSTEXT" and "Failsafe" in m.text]
    assert not before, f"failsafe before the loss: {before}"
    assert -0.03 <= late <= 0.5, \
        f"failsafe {late * 1000:+.0f} ms after {which} ran out on the vehicle clock (allowed 0 .. +500 ms)"
    # It levels and descends: the target is level at a thrust below hover, the attitude follows.
    targets = [m for _, m in after if m.get_type() == "ATTITUDE_TARGET" and fs_ms + 100 <= m.time_boot_ms < disarm_ms]
    assert targets, "no ATTITUDE_TARGET during the failsafe"
    descent = p["FS_DESC_THR"] * p["THR_HOVER"]
    for t in targets:
        q = t.q
        roll = math.degrees(math.atan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)))
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (q[0] * q[2] - q[3] * q[1])))))
        assert abs(roll) < 0.5 and abs(pitch) < 0.5, f"failsafe target not level at {t.time_boot_ms} ms: {roll:.2f}, {pitch:.2f}"
        assert abs(t.thrust - descent) < 1e-3 and t.thrust < p["THR_HOVER"], \
            f"failsafe thrust {t.thrust} at {t.time_boot_ms} ms, expected {descent:.4f} (below hover {p['THR_HOVER']})"
    level = [m for _, m in after if m.get_type() == "ATTITUDE" and fs_ms + 1500 <= m.time_boot_ms < disarm_ms]
    assert level, "no ATTITUDE from 1.5 s after the failsafe to the disarm"
    worst = max(max(abs(math.degrees(m.roll)), abs(math.degrees(m.pitch))) for m in level)
    assert worst < 3.0, f"not level 1.5 s after the failsafe: up to {worst:.2f} deg"
    critical = [m for _, m in after if m.get_type() == "HEARTBEAT" and m.base_mode & ARMED]
    assert critical and all(m.system_status == mavlink.MAV_STATE_CRITICAL for m in critical), \
        f"armed heartbeats during the failsafe say system_status {[m.system_status for m in critical]}"
    # And disarms later: after the failsafe, by the end of the descent time.
    assert fs_ms < disarm_ms <= fs_ms + (p["FS_DESC_TIME"] + 0.5) * 1000, \
        f"disarmed {(disarm_ms - fs_ms) / 1000:.2f} s after the failsafe (FS_DESC_TIME {p['FS_DESC_TIME']} s)"


# --- one chosen message lost: deterministic -----------------------------------------------

def has(type, pred=lambda m: True):
    return lambda data: any(m.get_type() == type and pred(m) for m in parse_datagram(data))


def test_a_lost_param_value_echo_is_recovered_by_the_daemons_retry(sitl, watcher, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), seed=SEED).start()
    try:
        g = start_gcs_behind(start_gcs, f"udp:127.0.0.1:{relay.port}")
        relay.drop_next(DOWN, has("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N"))
        started = time.monotonic()
        r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
        took = time.monotonic() - started
        counters = relay.stats()
    finally:
        relay.stop()
    assert counters[DOWN]["dropped"] == 1, counters
    assert r.status == 200 and r.json()["value"] == 12.5, r
    assert took >= 1.0, "confirmed before the retry: the echo was not the one dropped"
    assert watcher.param_read("PP_OMEGA_N") == 12.5


def test_an_arm_whose_ack_is_lost_is_answered_accepted_on_the_daemons_retry(sitl, watcher, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), seed=SEED).start()
    try:
        g = start_gcs_behind(start_gcs, f"udp:127.0.0.1:{relay.port}")
        g.wait_until("the estimator aligned (an arm accepted and undone)", lambda: (
            g.request("POST", "/arm").status == 200 and g.request("POST", "/disarm").status == 200), 10, interval=0.25)
        relay.drop_next(DOWN, has("COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
                                  and m.result == mavlink.MAV_RESULT_ACCEPTED))
        r = g.request("POST", "/arm")
        watcher.wait_armed(True, 3)
        counters = relay.stats()
    finally:
        relay.stop()
    assert counters[DOWN]["dropped"] == 1, counters
    assert r.status == 200, f"the vehicle armed, the API answered {r}"


def test_a_late_duplicate_of_an_older_param_set_does_not_revert_a_newer_value(sitl, watcher, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), seed=SEED).start()
    try:
        g = start_gcs_behind(start_gcs, f"udp:127.0.0.1:{relay.port}")
        held = []

        def hold(data):  # the first PARAM_SET of 12.5: keep a copy to deliver late
            if not held and any(m.get_type() == "PARAM_SET" and m.param_value == 12.5 for m in parse_datagram(data)):
                held.append(data)
            return False  # the original goes through
        relay.drop_next(UP, hold)
        assert g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5}).status == 200
        assert held, "the relay saw no PARAM_SET"
        assert g.request("PUT", "/params/PP_OMEGA_N", {"value": 13}).status == 200
        relay.vehicle_sock.sendto(held[0], relay.vehicle_addr)  # the duplicate, 1 PUT late
        # The vehicle drops it as a duplicate (no PARAM_VALUE answers it): give it time to arrive.
        time.sleep(0.5)
    finally:
        relay.stop()
    assert watcher.param_read("PP_OMEGA_N") == 13, "the vehicle went back to 12.5 after 13 was confirmed"


def test_a_put_is_not_answered_by_a_param_value_that_was_already_in_flight(sitl, watcher, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), Impairment(delay_s=0.05), seed=SEED).start()
    try:
        g = start_gcs_behind(start_gcs, f"udp:127.0.0.1:{relay.port}")
        # Another client reads the value: the vehicle's answer goes to every client, the daemon too,
        # and is 50 ms on its way when the PUT starts.
        mark = watcher.mark()
        watcher.send(watcher.mav.param_request_read_encode(1, 1, b"PP_OMEGA_N", -1))
        watcher.wait("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N", 2, since=mark)
        r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
        time.sleep(0.3)
    finally:
        relay.stop()
    held = watcher.param_read("PP_OMEGA_N")
    assert held == 12.5, f"the vehicle holds {held}"
    assert r.status == 200, f"the vehicle applied 12.5, the API answered {r}"

"""Fixtures for the end-to-end tests of fc-sitl: the vehicle process, its
parameter table, and a MAVLink 2 ground-station link to it."""

import os

os.environ["MAVLINK20"] = "1"  # pymavlink picks its wire protocol at import

import json
import socket
import subprocess
import threading
import time

import pytest
from pymavlink import mavutil

mavlink = mavutil.mavlink
VEHICLE = (1, 1)  # system, component


def fc_sitl_path():
    path = os.environ.get("FC_SITL")
    if not path:
        pytest.fail("FC_SITL is not set: export FC_SITL=/abs/path/to/fc-sitl "
                    "(cargo build --release -p fc --bin fc-sitl)", pytrace=False)
    if not os.access(path, os.X_OK):
        pytest.fail(f"FC_SITL={path} is not an executable file", pytrace=False)
    return path


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sitl:
    """One fc-sitl vehicle on a loopback UDP port; restartable with the same
    parameter file."""

    def __init__(self, exe, tmp_path):
        self.exe = exe
        self.port = free_udp_port()
        self.param_file = tmp_path / "params.bin"
        self.log_path = tmp_path / "fc-sitl.log"
        self.proc = None

    def start(self):
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [self.exe, "run", "--listen", f"127.0.0.1:{self.port}",
             "--param-file", str(self.param_file)],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT)
        self.started_at = time.time()  # the clock of pymavlink's message _timestamp

    def stop(self, kill=False):
        if self.proc is None:
            return
        if kill:
            self.proc.kill()
        else:
            self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.proc = None
        self.log.close()

    def state(self):
        rc = None if self.proc is None else self.proc.poll()
        return "running" if self.proc is not None and rc is None else f"not running (exit code {rc})"

    def log_tail(self, lines=40):
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


class Link:
    """A ground station's MAVLink connection to the vehicle. It keeps every
    message it received, so a wait can also look at messages that arrived
    while it was waiting for something else (pass `since=link.mark()` taken
    before sending the request)."""

    def __init__(self, sitl, heartbeat=True):
        self.sitl = sitl
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sitl.port}", source_system=255, source_component=190)
        self.mav = self.conn.mav
        self.received = []
        self._send_lock = threading.Lock()  # the heartbeat thread sends too
        self._stop = threading.Event()
        self._beat = threading.Thread(target=self._heartbeats, daemon=True) if heartbeat else None
        if self._beat:
            self._beat.start()

    def _heartbeats(self):
        # The vehicle learns its UDP clients from their packets, and its
        # arming check wants a live ground station.
        while not self._stop.is_set():
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                0, 0, mavlink.MAV_STATE_ACTIVE))
            self._stop.wait(0.5)

    def wait_until_talking(self, timeout=5.0):
        """Until the vehicle (started a moment ago) answers this client."""
        if self._beat:
            self.wait("HEARTBEAT", timeout=timeout, since=0)
            return
        # Without heartbeats of its own, the client makes itself known by asking.
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.param_read(index=0, timeout=0.5)
            except AssertionError:
                if time.monotonic() > deadline:
                    raise

    def close(self):
        self._stop.set()
        if self._beat:
            self._beat.join(2)
        self.conn.close()

    def send(self, msg):
        with self._send_lock:
            self.mav.send(msg)

    def send_raw(self, data):
        with self._send_lock:
            self.conn.write(bytes(data))

    def mark(self):
        return len(self.received)

    def _receive(self, timeout):
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self.received.append(m)

    def pump(self, seconds):
        """Receive (and keep) everything for `seconds`."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            self._receive(min(left, 0.05))

    def messages(self, type, pred=lambda m: True, since=0):
        return [m for m in self.received[since:]
                if m.get_type() == type and m.get_srcSystem() == VEHICLE[0] and pred(m)]

    def wait(self, type, pred=lambda m: True, timeout=3.0, since=None, what=""):
        """The first `type` message from the vehicle matching `pred` received
        after mark `since` (default: from now on)."""
        i = self.mark() if since is None else since
        deadline = time.monotonic() + timeout
        while True:
            for m in self.received[i:]:
                if m.get_type() == type and m.get_srcSystem() == VEHICLE[0] and pred(m):
                    return m
            i = self.mark()
            left = deadline - time.monotonic()
            if left <= 0:
                texts = [t.text for t in self.messages("STATUSTEXT")][-5:]
                raise AssertionError(f"no {type} {what} within {timeout:.1f} s; vehicle {self.sitl.state()}; "
                                     f"last STATUSTEXTs: {texts}")
            self._receive(min(left, 0.05))

    def assert_absent(self, type, seconds, pred=lambda m: True, since=None):
        since = self.mark() if since is None else since
        self.pump(seconds)
        found = self.messages(type, pred, since)
        assert not found, f"unexpected {type}: {found[0]}"

    def rate(self, type, seconds):
        """Messages of `type` per second over the next `seconds`."""
        mark = self.mark()
        start = time.monotonic()
        self.pump(seconds)
        return len(self.messages(type, since=mark)) / (time.monotonic() - start)

    def command(self, command, *params, timeout=3.0):
        """COMMAND_LONG to the vehicle; returns its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        mark = self.mark()
        self.send(self.mav.command_long_encode(*VEHICLE, command, 0, *p))
        return self.wait("COMMAND_ACK", lambda m: m.command == command, timeout, mark,
                         what=f"for command {command}")

    def arm(self, within=5.0):
        """Arm, retrying while the estimator is still aligning."""
        deadline = time.monotonic() + within
        while True:
            mark = self.mark()
            ack = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                return ack
            texts = [t.text for t in self.messages("STATUSTEXT", since=mark)]
            assert ack.result in (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED), \
                f"arm answered {ack.result}; STATUSTEXT {texts}"
            assert time.monotonic() < deadline, f"still not armed after {within} s; last refusal: {texts}"
            self.pump(0.25)

    def wait_armed(self, armed, timeout=3.0):
        return self.wait("HEARTBEAT",
                         lambda hb: bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == armed,
                         timeout, what=f"with armed={armed}")

    def param_read(self, name=None, index=-1, timeout=3.0):
        """PARAM_REQUEST_READ by name (index -1) or by index; returns the PARAM_VALUE."""
        mark = self.mark()
        self.send(self.mav.param_request_read_encode(*VEHICLE, (name or "").encode(), index))
        pred = (lambda m: m.param_id == name) if name else (lambda m: m.param_index == index)
        return self.wait("PARAM_VALUE", pred, timeout, mark, what=f"for {name or index}")

    def param_set(self, name, value, param_type):
        """Send PARAM_SET; returns the mark to wait on its answers from."""
        mark = self.mark()
        self.send(self.mav.param_set_encode(*VEHICLE, name.encode(), value, param_type))
        return mark


@pytest.fixture(scope="session")
def param_table():
    """The vehicle's parameter table, from `fc-sitl params --json`, by name."""
    out = subprocess.run([fc_sitl_path(), "params", "--json"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, f"fc-sitl params --json failed ({out.returncode}): {out.stderr}"
    return {p["name"]: p for p in json.loads(out.stdout)}


@pytest.fixture
def sitl(tmp_path):
    vehicle = Sitl(fc_sitl_path(), tmp_path)
    vehicle.start()
    yield vehicle
    state = vehicle.state()
    vehicle.stop()
    # Shown by pytest only when the test failed.
    print(f"fc-sitl was {state} at teardown; log {vehicle.log_path}:\n{vehicle.log_tail()}")


@pytest.fixture
def mav(sitl):
    link = Link(sitl)
    link.wait_until_talking()
    yield link
    link.close()


@pytest.fixture
def silent_mav(sitl):
    """A link that sends no heartbeats of its own."""
    link = Link(sitl, heartbeat=False)
    link.wait_until_talking()
    yield link
    link.close()

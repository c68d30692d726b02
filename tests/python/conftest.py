"""Fixtures for the end-to-end tests of fc-sitl: the vehicle process, its
parameter table, and a MAVLink 2 ground-station link to it; and for those of
gcs, the ground-station daemon: the daemon process with its HTTP API, and a
socat pty pair standing in for a serial cable."""

import os

os.environ["MAVLINK20"] = "1"  # pymavlink picks its wire protocol at import

import http.client
import json
import queue
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from types import SimpleNamespace

import pytest
from pymavlink import mavutil

mavlink = mavutil.mavlink
VEHICLE = (1, 1)  # system, component


def binary_path(var, build):
    """The executable named by environment variable `var` (tests/run.sh sets it)."""
    path = os.environ.get(var)
    if not path:
        pytest.fail(f"{var} is not set: export {var}=/abs/path/to/the/binary ({build})", pytrace=False)
    if not os.access(path, os.X_OK):
        pytest.fail(f"{var}={path} is not an executable file", pytrace=False)
    return path


def fc_sitl_path():
    return binary_path("FC_SITL", "cargo build -p sim --bin fc-sitl")


def free_port(kind):
    """A loopback port the kernel has just handed out (socket.SOCK_DGRAM or SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port():
    return free_port(socket.SOCK_DGRAM)


class Sitl:
    """One fc-sitl vehicle on a loopback UDP port; restartable with the same
    parameter file."""

    def __init__(self, exe, tmp_path, extra_args=()):
        self.exe = exe
        self.port = free_udp_port()
        self.param_file = tmp_path / "params.bin"
        self.log_path = tmp_path / "fc-sitl.log"
        self.extra_args = list(extra_args)  # e.g. a serial link: ["--mavlink", "serial:PATH:BAUD"]
        self.proc = None

    def start(self):
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [self.exe, "run", "--listen", f"127.0.0.1:{self.port}",
             "--param-file", str(self.param_file), *self.extra_args],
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

    def __init__(self, sitl, heartbeat=True, source_system=255):
        self.sitl = sitl
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sitl.port}", source_system=source_system, source_component=190)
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

    def vehicle_rate(self, type, seconds):
        """Messages of `type` (one with time_boot_ms) per second of the
        vehicle's clock, over the next `seconds` of wall time."""
        mark = self.mark()
        self.pump(seconds)
        got = self.messages(type, since=mark)
        assert len(got) >= 2, f"{len(got)} {type} in {seconds} s"
        return (len(got) - 1) / ((got[-1].time_boot_ms - got[0].time_boot_ms) / 1000)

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


# --- the ground-station daemon (gcs) ----------------------------------------

def gcs_path():
    return binary_path("GCS", "cargo build -p gcs")


def free_tcp_port():
    return free_port(socket.SOCK_STREAM)


class Response:
    def __init__(self, status, headers, body):
        self.status, self.headers, self.body = status, headers, body

    def json(self):
        return json.loads(self.body)

    @property
    def text(self):
        return self.body.decode(errors="replace")

    def __repr__(self):
        return f"HTTP {self.status}: {self.text[:300]}"


class Gcs:
    """One gcs daemon with its HTTP API on a free loopback port and its
    MAVLink endpoints on free loopback UDP ports (`udpin`, one per client),
    never the default 14550/14551. Without `link` it runs its own SITL
    vehicle. It keeps every line it prints, so a wait can look for one
    (pass `since=gcs.mark()` taken before the event)."""

    def __init__(self, exe, tmp_path, name="gcs", link=None, clients=1, token=None, data_dir=None, extra_args=(),
                 preexec_fn=None, http_host="127.0.0.1"):
        self.exe = exe
        self.data_dir = data_dir or tmp_path / f"{name}-data"
        self.given_token = token
        self.log_path = tmp_path / f"{name}.log"
        self.http_port = free_tcp_port()
        self.http_host = http_host
        self.udpin_ports = [free_udp_port() for _ in range(clients)]
        self.link = link
        self.extra_args = list(extra_args)
        self.preexec_fn = preexec_fn  # run in the child before exec, e.g. to set a resource limit
        self.proc = None
        self.lines = []
        self._lines_changed = threading.Condition()

    @property
    def url(self):
        return f"http://127.0.0.1:{self.http_port}"

    def start(self, wait_vehicle=True, timeout=10.0):
        args = [self.exe, "--data-dir", str(self.data_dir), "--http", f"{self.http_host}:{self.http_port}",
                "--no-default-endpoints"]
        for port in self.udpin_ports:
            args += ["--endpoint", f"udpin:127.0.0.1:{port}"]
        if self.link:
            args += ["--link", self.link]
        env = dict(os.environ)
        env.pop("GCS_TOKEN", None)
        if self.given_token:
            env["GCS_TOKEN"] = self.given_token  # out of `ps`'s sight, as a user should
        self.proc = subprocess.Popen(args + self.extra_args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, errors="replace",
                                     preexec_fn=self.preexec_fn, env=env)
        self.started_at = time.time()
        self._reader = threading.Thread(target=self._read, args=(self.proc.stdout,), daemon=True)
        self._reader.start()
        ready = self.wait_line(r"gcs: dashboard and API on (http://\S+/)", timeout, since=0)
        assert ready.match[1] == f"http://{self.http_host}:{self.http_port}/", ready.text
        stored = self.data_dir / "api-token"
        self.token = self.given_token or (stored.read_text().strip() if stored.exists() else None)
        if wait_vehicle:
            self.wait_vehicle()

    def _read(self, out):
        with open(self.log_path, "a") as log:
            for line in out:
                log.write(line)
                log.flush()
                with self._lines_changed:
                    self.lines.append((time.time(), line.rstrip("\n")))
                    self._lines_changed.notify_all()

    def mark(self):
        with self._lines_changed:
            return len(self.lines)

    def wait_line(self, pattern, timeout=5.0, since=None):
        """The first printed line matching `pattern` after mark `since`
        (default: from now on); returns it as `.text`, `.match` and `.at`, its time."""
        i = self.mark() if since is None else since
        deadline = time.monotonic() + timeout
        with self._lines_changed:
            while True:
                for at, line in self.lines[i:]:
                    if m := re.search(pattern, line):
                        return SimpleNamespace(text=line, match=m, at=at)
                i = len(self.lines)
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise AssertionError(f"gcs printed no line matching {pattern!r} within {timeout:.1f} s; "
                                         f"gcs {self.state()}; output:\n{self.log_tail()}")
                self._lines_changed.wait(min(left, 0.1))

    def stop(self):
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)  # Ctrl-C: its graceful stop
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._reader.join(5)
        self.proc = None

    def state(self):
        rc = None if self.proc is None else self.proc.poll()
        return "running" if self.proc is not None and rc is None else f"not running (exit code {rc})"

    def log_tail(self, lines=40):
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])

    # --- HTTP API ---------------------------------------------------------

    def request(self, method, path, body=None, token=True, headers=None, timeout=15.0):
        """One HTTP request to the API (path under /api/v1); `body` is sent
        as JSON unless it is bytes or str. Never raises for an HTTP status."""
        hdrs = dict(headers or {})
        if token:
            hdrs["Authorization"] = f"Bearer {self.token if token is True else token}"
        if body is not None and not isinstance(body, (bytes, str)):
            body = json.dumps(body)
            hdrs.setdefault("Content-Type", "application/json")
        if isinstance(body, str):
            body = body.encode()
        conn = http.client.HTTPConnection("127.0.0.1", self.http_port, timeout=timeout)
        try:
            conn.request(method, f"/api/v1{path}", body=body, headers=hdrs)
            r = conn.getresponse()
            return Response(r.status, r.headers, r.read())
        finally:
            conn.close()

    def get(self, path):
        """GET that must succeed; returns the JSON."""
        r = self.request("GET", path, token=False)
        assert r.status == 200, f"GET {path}: {r}"
        return r.json()

    def wait_until(self, what, probe, timeout=5.0, interval=0.05):
        """Poll `probe()` (an API read) until it returns something true; returns that."""
        deadline = time.monotonic() + timeout
        last = None
        while True:
            try:
                last = probe()
            except (AssertionError, KeyError, TypeError, ValueError) as e:
                last = e
            else:
                if last:
                    return last
            if time.monotonic() > deadline:
                raise AssertionError(f"not {what} within {timeout:.1f} s (last: {last!r}); gcs {self.state()}; "
                                     f"output:\n{self.log_tail(15)}")
            time.sleep(interval)  # an HTTP read has no message to wait on

    def wait_vehicle(self, timeout=10.0):
        """Until the vehicle is connected and the parameter cache complete."""
        def ready():
            v = self.get("/vehicle")
            return v["connected"] and v["params"]["count"] and v["params"]["received"] == v["params"]["count"] and v
        return self.wait_until("connected with every parameter", ready, timeout)

    def tlog_path(self):
        logs = sorted((self.data_dir / "tlogs").glob("session-*.tlog"))
        assert len(logs) == 1, f"telemetry logs: {logs}"
        return logs[0]


class GcsClient:
    """What a Link needs of the far end when it talks to one of the daemon's
    udpin endpoints instead of the vehicle."""

    def __init__(self, gcs, index=0):
        self.gcs, self.port = gcs, gcs.udpin_ports[index]

    def state(self):
        return f"behind gcs, which is {self.gcs.state()}"


@pytest.fixture
def start_gcs(tmp_path):
    """Start daemons (`start_gcs(link=..., clients=...)`); all are stopped at teardown."""
    started = []

    def start(wait_vehicle=True, **kw):
        g = Gcs(gcs_path(), tmp_path, name=f"gcs{len(started) or ''}", **kw)
        started.append(g)
        g.start(wait_vehicle=wait_vehicle)
        return g

    yield start
    for g in started:
        state = g.state()
        g.stop()
        print(f"gcs was {state} at teardown; log {g.log_path}:\n{g.log_tail()}")


@pytest.fixture
def gcs(start_gcs):
    """The daemon with its built-in SITL vehicle and one udpin endpoint."""
    return start_gcs()


@pytest.fixture
def gcs_mav(gcs):
    """A pymavlink ground station on the daemon's udpin endpoint."""
    link = Link(GcsClient(gcs))
    link.wait_until_talking()
    yield link
    link.close()


class Socat:
    """A pty pair joined by socat, as a serial cable: the links `a` and `b`
    in the test's directory name the two ends. Restartable with the same names."""

    def __init__(self, tmp_path):
        self.a, self.b = tmp_path / "tty-a", tmp_path / "tty-b"
        self.log_path = tmp_path / "socat.log"
        self.proc = None

    def start(self, timeout=5.0):
        exe = shutil.which("socat")
        if exe is None:
            pytest.fail("socat is not installed (Debian: apt-get install socat)", pytrace=False)
        self.proc = subprocess.Popen(
            [exe, "-d", "-d", f"pty,raw,echo=0,link={self.a}", f"pty,raw,echo=0,link={self.b}"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        lines = queue.Queue()
        threading.Thread(target=self._read, args=(self.proc.stderr, lines), daemon=True).start()
        deadline = time.monotonic() + timeout
        # With -d -d socat says when both ptys (and their links) exist.
        while True:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"socat did not start within {timeout} s:\n{self.log_path.read_text()}")
            if line is None:
                raise AssertionError(f"socat exited ({self.proc.wait()}):\n{self.log_path.read_text()}")
            if "starting data transfer loop" in line:
                break
        self.ready_at = time.time()
        assert self.a.exists() and self.b.exists()

    def _read(self, err, lines):
        with open(self.log_path, "a") as log:
            for line in err:
                log.write(line)
                log.flush()
                lines.put(line)
        lines.put(None)

    def stop(self):
        if self.proc is None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.proc = None


@pytest.fixture
def socat(tmp_path):
    pair = Socat(tmp_path)
    pair.start()
    yield pair
    pair.stop()


@pytest.fixture
def gcs_client():
    """Connect pymavlink ground stations to daemons (`gcs_client(gcs)`); closed at teardown."""
    links = []

    def connect(gcs, index=0, source_system=255, heartbeat=True):
        link = Link(GcsClient(gcs, index), heartbeat=heartbeat, source_system=source_system)
        links.append(link)
        link.wait_until_talking()
        return link

    yield connect
    for link in links:
        link.close()


@pytest.fixture
def serial_sitl(tmp_path, socat):
    """fc-sitl with a serial link on end `a` of the socat cable (and UDP on a free port)."""
    vehicle = Sitl(fc_sitl_path(), tmp_path, extra_args=["--mavlink", f"serial:{socat.a}:115200"])
    vehicle.start()
    yield vehicle
    state = vehicle.state()
    vehicle.stop()
    print(f"fc-sitl was {state} at teardown; log {vehicle.log_path}:\n{vehicle.log_tail()}")


class MavsdkServer:
    """mavsdk_server (shipped by mavsdk-grpc) on a free gRPC port, linked to
    a daemon's udpin endpoint as `udpout://`, so that it sends first."""

    def __init__(self, gcs, tmp_path):
        import mavsdk_grpc
        self.exe = os.path.join(os.path.dirname(mavsdk_grpc.__file__), "bin", "mavsdk_server")
        self.grpc_port = free_tcp_port()
        self.url = f"udpout://127.0.0.1:{gcs.udpin_ports[0]}"
        self.log_path = tmp_path / "mavsdk_server.log"
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen([self.exe, "-p", str(self.grpc_port), self.url],
                                     stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT)

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.log.close()


@pytest.fixture
def mavsdk_server(gcs, tmp_path):
    server = MavsdkServer(gcs, tmp_path)
    yield server
    server.stop()
    log = server.log_path.read_text(errors="replace").splitlines()
    print(f"mavsdk_server log {server.log_path}:\n" + "\n".join(log[-30:]))


@pytest.fixture
def gcs_exe():
    return gcs_path()


# --- firmware in the loop ------------------------------------------------------

def fc_qemu_path():
    return binary_path("FC_QEMU", "cargo fw-qemu")


@pytest.fixture
def fil(tmp_path):
    """The fc-qemu firmware on QEMU with `fc-sitl hil-plant` as its plant,
    at real time; ground stations link to `fil.udp_port`."""
    from fil import Fil
    f = Fil(fc_qemu_path(), fc_sitl_path(), str(tmp_path / "fil")).start()
    yield f
    state = f.state()
    f.stop()
    print(f"firmware in the loop was {state} at teardown:\n{f.log_tail()}")

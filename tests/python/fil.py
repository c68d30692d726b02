"""Firmware in the loop: the fc-qemu firmware on QEMU's mps2-an385 with its
UART on a loopback TCP port, and `fc-sitl hil-plant` on the other end of it,
which runs the plant and gives ground stations a UDP port to the firmware.
Used by the tests (test_fil.py) and by the cycle benchmark
(tests/bench/fil_cycles.py)."""

import os
import shutil
import socket
import subprocess
import threading
import time

QEMU_MACHINE = "mps2-an385"


def free_port(kind):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def qemu_path():
    exe = shutil.which("qemu-system-arm")
    if exe is None:
        raise RuntimeError("qemu-system-arm is not installed (Debian: apt-get install qemu-system-arm)")
    return exe


class Fil:
    """One firmware-in-the-loop vehicle: QEMU running `firmware` (an ELF) and
    the plant linked to it. Ground stations talk to `udp_port`."""

    def __init__(self, firmware, fc_sitl, log_dir, plant_args=(), speed=1.0):
        self.firmware, self.fc_sitl = str(firmware), str(fc_sitl)
        self.log_dir = log_dir
        self.tcp_port = free_port(socket.SOCK_STREAM)
        self.udp_port = free_port(socket.SOCK_DGRAM)
        self.plant_args = list(plant_args)
        self.speed = speed
        self.qemu = self.plant = None

    def start(self):
        os.makedirs(self.log_dir, exist_ok=True)
        self.qemu_log = open(os.path.join(self.log_dir, "qemu.log"), "ab")
        self.plant_log = open(os.path.join(self.log_dir, "hil-plant.log"), "ab")
        # -icount shift=0: one instruction per virtual nanosecond, so the
        # firmware's cycle timer counts instructions, the same every run.
        self.qemu = subprocess.Popen(
            [qemu_path(), "-M", QEMU_MACHINE, "-nographic", "-monitor", "none", "-icount", "shift=0",
             "-kernel", self.firmware,
             "-serial", f"tcp:127.0.0.1:{self.tcp_port},server=on,wait=on,nodelay=on"],
            stdin=subprocess.DEVNULL, stdout=self.qemu_log, stderr=subprocess.STDOUT)
        self.plant = subprocess.Popen(
            [self.fc_sitl, "hil-plant", "--firmware", f"127.0.0.1:{self.tcp_port}",
             "--listen", f"127.0.0.1:{self.udp_port}", "--speed", str(self.speed), *self.plant_args],
            stdin=subprocess.DEVNULL, stdout=self.plant_log, stderr=subprocess.STDOUT)
        return self

    def state(self):
        parts = []
        for name, p in (("qemu", self.qemu), ("hil-plant", self.plant)):
            rc = None if p is None else p.poll()
            parts.append(f"{name} {'running' if p is not None and rc is None else f'exited ({rc})'}")
        return ", ".join(parts)

    def log_tail(self, lines=30):
        out = []
        for name in ("hil-plant.log", "qemu.log"):
            path = os.path.join(self.log_dir, name)
            if os.path.exists(path):
                with open(path, errors="replace") as f:
                    out.append(f"--- {name}\n" + "".join(f.readlines()[-lines:]))
        return "\n".join(out)

    def stop(self):
        for p in (self.plant, self.qemu):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
        for f in (getattr(self, "qemu_log", None), getattr(self, "plant_log", None)):
            if f:
                f.close()
        self.qemu = self.plant = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def wait_for(what, predicate, timeout, interval=0.05):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


class GroundStation:
    """A pymavlink ground station on the plant's UDP port for the benches:
    a GCS heartbeat every 0.5 s from its own thread, sends under a lock,
    and MAVLink 2 signing with `key` (32 bytes) if given."""

    def __init__(self, port, key=None):
        from pymavlink import mavutil
        self.mavlink = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        if key:
            self.conn.setup_signing(key, sign_outgoing=True, link_id=1)
        self.lock = threading.Lock()
        self.stop = threading.Event()
        threading.Thread(target=self._beat, daemon=True).start()

    def _beat(self):
        m = self.mavlink
        while not self.stop.is_set():
            self.send(self.conn.mav.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            self.stop.wait(0.5)

    def send(self, msg):
        with self.lock:
            self.conn.mav.send(msg)

    def recv(self, types, timeout):
        return self.conn.recv_match(type=types, blocking=True, timeout=timeout)

    def close(self):
        self.stop.set()
        self.conn.close()

#!/usr/bin/env python3
"""Instructions the firmware spends on MAVLink 2 message signing.

Run from the repository root after `cargo fw-qemu` and `cargo build -p sim
--bin fc-sitl` (needs Debian's qemu-system-arm and the .venv of
tests/python/requirements.txt):

    .venv/bin/python tests/bench/signing_cycles.py \
        [--firmware target/thumbv7m-none-eabi/firmware/fc-qemu] [--fc-sitl target/debug/fc-sitl] [--windows 5]

It boots the firmware on QEMU's mps2-an385 under `-icount shift=0` with
`fc-sitl hil-plant` as its plant (see tests/bench/fil_cycles.py: the
firmware's LOOP_AVG is then instructions per 10 ms cycle, and a cycle
includes encoding that cycle's telemetry), disarmed on the ground, twice:
without a key, and with one (`hil-plant --signing-key`, which sets it on
the firmware by SETUP_SIGNING and signs its HIL_SENSOR frames; the ground
station signs too). In each run it reads LOOP_AVG with every default
stream, then with ATTITUDE (100 Hz: one frame a cycle) turned off by
MAV_CMD_SET_MESSAGE_INTERVAL. The signing of one ATTITUDE frame is the
difference of those two differences; the whole cost of signing at the
default telemetry is the difference of the two runs with every stream on.
"""

import argparse
import hashlib
import os
import sys
import tempfile
import time

os.environ["MAVLINK20"] = "1"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

from fil import Fil, GroundStation as Gcs  # noqa: E402
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
PASSPHRASE = "vetor-bench-passphrase"
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
DUE_CYCLES_PER_SAMPLE = 840_000


def loop_avg(gcs, windows, signed):
    """Mean LOOP_AVG over `windows` reports after the next one (a whole window)."""
    values, skipped = [], False
    deadline = time.monotonic() + 20 + 2 * windows
    while len(values) < windows:
        assert time.monotonic() < deadline, f"only {len(values)} LOOP_AVG reports"
        m = gcs.recv("NAMED_VALUE_INT", 2)
        if m is None or m.name != "LOOP_AVG":
            continue
        assert m._signed == signed, f"LOOP_AVG signed={m._signed}, expected {signed}"
        if skipped:
            values.append(m.value)
        skipped = True
    return sum(values) / len(values)


def set_attitude_interval(gcs, interval_us):
    deadline = time.monotonic() + 10
    while True:
        gcs.send(gcs.conn.mav.command_long_encode(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                  ATTITUDE, interval_us, 0, 0, 0, 0, 0))
        ack = gcs.recv("COMMAND_ACK", 1)
        if ack and ack.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
            return
        assert time.monotonic() < deadline, "SET_MESSAGE_INTERVAL not answered"


def measure(args, key_file, log_dir):
    plant_args = ["--signing-key", key_file] if key_file else []
    fil = Fil(args.firmware, args.fc_sitl, log_dir, plant_args=plant_args, speed=0).start()
    key = hashlib.sha256(PASSPHRASE.encode()).digest() if key_file else None
    gcs = Gcs(fil.udp_port, key)
    try:
        if gcs.recv("HEARTBEAT", 15) is None:
            raise RuntimeError(f"no HEARTBEAT from the firmware ({fil.state()})\n{fil.log_tail()}")
        every = loop_avg(gcs, args.windows, bool(key))
        set_attitude_interval(gcs, -1)
        without_attitude = loop_avg(gcs, args.windows, bool(key))
        return every, without_attitude
    finally:
        gcs.close()
        fil.stop()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--firmware", default="target/thumbv7m-none-eabi/firmware/fc-qemu")
    p.add_argument("--fc-sitl", default="target/debug/fc-sitl")
    p.add_argument("--windows", type=int, default=5, help="one-second windows per reading")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="vetor-signing-bench-") as tmp:
        key_file = os.path.join(tmp, "key")
        with open(key_file, "w") as f:
            f.write(PASSPHRASE + "\n")
        os.chmod(key_file, 0o600)
        plain = measure(args, None, os.path.join(tmp, "plain"))
        signed = measure(args, key_file, os.path.join(tmp, "signed"))
    per_frame = (signed[0] - signed[1]) - (plain[0] - plain[1])
    print("| instructions per 10 ms cycle (LOOP_AVG) | no key | key |")
    print("|---|---:|---:|")
    print(f"| every default stream | {plain[0]:,.0f} | {signed[0]:,.0f} |")
    print(f"| without ATTITUDE | {plain[1]:,.0f} | {signed[1]:,.0f} |")
    print()
    print(f"signing one ATTITUDE frame (53 bytes signed): {per_frame:,.0f} instructions")
    print(f"signing at the default telemetry: {signed[0] - plain[0]:,.0f} instructions per cycle, "
          f"{100 * (signed[0] - plain[0]) / DUE_CYCLES_PER_SAMPLE:.2f} % of the Due's 840,000 cycles")


if __name__ == "__main__":
    main()

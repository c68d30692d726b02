#!/usr/bin/env python3
"""Instructions per 100 Hz control cycle of the firmware, per controller.

Run from the repository root after `cargo fw-qemu` and `cargo build -p sim
--bin fc-sitl` (needs Debian's qemu-system-arm and the .venv of
tests/python/requirements.txt):

    .venv/bin/python tests/bench/fil_cycles.py \
        [--firmware target/thumbv7m-none-eabi/firmware/fc-qemu] [--fc-sitl target/debug/fc-sitl] \
        [--controllers pole-placement,lqr,tvlqr,pid,robust-lqr] [--windows 5] [--budget pole-placement=30000,...]

For each controller it boots the firmware on QEMU's mps2-an385 (Cortex-M3)
under `-icount shift=0`, flies it in the loop with `fc-sitl hil-plant` (set
CTRL_TYPE, arm, climb, hover, then a 10 deg roll step), and collects the
firmware's own LOOP_AVG and LOOP_MAX (NAMED_VALUE_INT, once a second): the
virtual nanoseconds of one cycle, timed by SysTick around the estimator, the
controller, the mixer and the encoding of that cycle's telemetry. Under
shift=0 one instruction takes one virtual nanosecond, so these are instruction
counts, the same on every run and on any host. SysTick ticks at 25 MHz on this
board, so each figure is a multiple of 40 instructions.

The Due runs 840,000 cycles per 10 ms sample; a Cortex-M3 needs somewhat more
cycles than instructions (loads, taken branches, flash wait states), so the
table gives the share of that budget the instruction count alone takes.
"""

import argparse
import os
import sys
import tempfile
import time

os.environ["MAVLINK20"] = "1"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

from fil import Fil, GroundStation as Gcs  # noqa: E402
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
# By name, with each one's CTRL_TYPE (4 is the tilt quad's).
CTRL_TYPE = {"pole-placement": 0, "lqr": 1, "tvlqr": 2, "pid": 3, "robust-lqr": 5}
CONTROLLERS = list(CTRL_TYPE)
HOVER_THRUST = 0.2749
DUE_CYCLES_PER_SAMPLE = 840_000
TARGETS = {"pole-placement": 30_000, "tvlqr": 140_000}


def quaternion_roll(roll_rad):
    import math
    return [math.cos(roll_rad / 2), math.sin(roll_rad / 2), 0.0, 0.0]


def measure(args, controller, log_dir):
    fil = Fil(args.firmware, args.fc_sitl, log_dir, speed=0).start()
    gcs = Gcs(fil.udp_port)
    try:
        if gcs.recv("HEARTBEAT", 15) is None:
            raise RuntimeError(f"no HEARTBEAT from the firmware ({fil.state()})\n{fil.log_tail()}")
        index = CTRL_TYPE[controller]
        gcs.send(gcs.conn.mav.param_set_encode(1, 1, b"CTRL_TYPE", float(index), mavlink.MAV_PARAM_TYPE_INT32))
        deadline = time.monotonic() + 10
        while True:
            pv = gcs.recv("PARAM_VALUE", 1)
            if pv and pv.param_id == "CTRL_TYPE" and int(pv.param_value) == index:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"CTRL_TYPE={index} not confirmed")
        deadline = time.monotonic() + 20
        while True:  # until the estimator has aligned and arming is accepted
            gcs.send(gcs.conn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            ack = gcs.recv("COMMAND_ACK", 1)
            if ack and ack.command == 400 and ack.result == 0:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"arming refused: {ack}")
        t_armed = None
        samples = []
        deadline = time.monotonic() + 120
        while len(samples) < args.windows:
            msg = gcs.recv(["ATTITUDE", "NAMED_VALUE_INT"], 2)
            if time.monotonic() > deadline:
                raise RuntimeError(f"only {len(samples)} loop reports in flight")
            if msg is None:
                continue
            if msg.get_type() == "ATTITUDE":
                t = msg.time_boot_ms / 1000
                t_armed = t if t_armed is None else t_armed
                flight = t - t_armed
                thrust = 0.33 if flight < 1.5 else HOVER_THRUST
                roll = 0.0 if flight < 3.0 else 0.1745
                gcs.send(gcs.conn.mav.set_attitude_target_encode(
                    msg.time_boot_ms, 1, 1, 0b00000111, quaternion_roll(roll), 0, 0, 0, thrust))
            elif t_armed is not None and msg.time_boot_ms / 1000 - t_armed > 2.5:
                # Windows that end after the climb: the vehicle is flying.
                if msg.name == "LOOP_AVG":
                    samples.append([msg.value, None])
                elif msg.name == "LOOP_MAX" and samples and samples[-1][1] is None:
                    samples[-1][1] = msg.value
        return samples
    finally:
        gcs.close()
        fil.stop()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--firmware", default="target/thumbv7m-none-eabi/firmware/fc-qemu")
    p.add_argument("--fc-sitl", default="target/debug/fc-sitl")
    p.add_argument("--controllers", default=",".join(CONTROLLERS))
    p.add_argument("--windows", type=int, default=5, help="one-second windows in flight per controller")
    p.add_argument("--budget", default="",
                   help="CONTROLLER=N,...: fail if a controller's mean instructions per cycle exceed N")
    args = p.parse_args()
    budget = {}
    for item in filter(None, args.budget.split(",")):
        name, _, n = item.partition("=")
        if name not in CONTROLLERS or not n.isdigit():
            p.error(f"--budget: {item!r} is not CONTROLLER=INSTRUCTIONS (controllers: {', '.join(CONTROLLERS)})")
        budget[name] = int(n)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vetor-fil-bench-") as tmp:
        for c in args.controllers.split(","):
            s = [w for w in measure(args, c, os.path.join(tmp, c)) if w[1] is not None]
            mean = sum(a for a, _ in s) / len(s)
            worst = max(m for _, m in s)
            rows.append((c, mean, worst))
            print(f"{c}: {len(s)} windows, mean {mean:.0f}, max {worst}", file=sys.stderr)
    print("| controller | instructions per cycle, mean | max | share of the Due's 840,000 cycles | target |")
    print("|---|---:|---:|---:|---:|")
    for c, mean, worst in rows:
        target = f"< {TARGETS[c]:,}" if c in TARGETS else ""
        print(f"| {c} | {mean:,.0f} | {worst:,} | {100 * mean / DUE_CYCLES_PER_SAMPLE:.1f} % | {target} |")
    over = [f"{c}: {mean:,.0f} > {budget[c]:,}" for c, mean, _ in rows if c in budget and mean > budget[c]]
    if over:
        sys.exit("fil_cycles: over the cycle budget: " + "; ".join(over))


if __name__ == "__main__":
    main()

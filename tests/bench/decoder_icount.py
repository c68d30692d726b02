#!/usr/bin/env python3
"""The firmware frame decoder's cost on the target, in instructions per byte.

Boots `fc-qemu-bench` (built by `cargo fw-qemu-bench`) on QEMU's mps2-an385
under `-icount shift=0`, where a nanosecond of virtual time is one
instruction, and prints what it measured for a stream of 0xFE bytes, random
bytes and valid frames: the decoder alone and `Vehicle::receive` (decoding
and handling each frame). The figures are deterministic. With `--max N` it
fails when the worst stream costs the decoder more than N instructions per
byte.

    cargo fw-qemu-bench
    python3 tests/bench/decoder_icount.py target/thumbv7m-none-eabi/firmware/fc-qemu-bench --max 200
"""

import argparse
import re
import subprocess
import sys
import threading

LINE = re.compile(
    r"decoder (\S+) bytes (\d+) frames (\d+) decoder_ns (\d+) receive_ns (\d+) "
    r"decoder_per_byte \S+ receive_per_byte \S+"
)
# The Due: 84 MHz, and a 115200-baud UART carries 11,520 bytes a second.
DUE_HZ = 84e6
UART_BYTES_PER_S = 115200 / 10


def run(elf, timeout_s):
    cmd = ["qemu-system-arm", "-M", "mps2-an385", "-nographic", "-monitor", "none",
           "-icount", "shift=0", "-kernel", elf]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rows = []
    # A firmware that prints nothing must not hang the run.
    watchdog = threading.Timer(timeout_s, proc.kill)
    watchdog.start()
    try:
        for line in proc.stdout:
            m = LINE.search(line)
            if m:
                case, n, frames, dec_ns, rx_ns = m.groups()
                rows.append((case, int(n), int(frames), int(dec_ns), int(rx_ns)))
            if line.strip() == "done":
                break
    finally:
        watchdog.cancel()
        proc.kill()
        proc.wait()
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("elf")
    ap.add_argument("--max", type=float, help="fail if the decoder's worst stream costs more instructions per byte")
    ap.add_argument("--timeout", type=float, default=120.0)
    args = ap.parse_args()
    rows = run(args.elf, args.timeout)
    if len(rows) != 3:
        sys.exit(f"decoder_icount: expected 3 streams from the firmware, got {rows}")
    print(f"{'stream':<8} {'bytes':>6} {'frames':>6} {'decoder insn/B':>15} {'receive insn/B':>15} {'Due at 115200 baud':>19}")
    worst = 0.0
    for case, n, frames, dec_ns, rx_ns in rows:
        dec, rx = dec_ns / n, rx_ns / n
        worst = max(worst, dec)
        load = rx * UART_BYTES_PER_S / DUE_HZ * 100
        print(f"{case:<8} {n:>6} {frames:>6} {dec:>15.1f} {rx:>15.1f} {load:>18.2f}%")
    print(f"worst decoder cost: {worst:.1f} instructions per byte")
    if args.max is not None and worst > args.max:
        sys.exit(f"decoder_icount: {worst:.1f} instructions per byte is over the budget of {args.max}")


if __name__ == "__main__":
    main()

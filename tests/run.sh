#!/usr/bin/env bash
# All of Vetor's tests: formatting, lints, the firmware-target builds, the
# Rust unit and integration tests, then the end-to-end tests with real
# processes and clients: Python (pymavlink, MAVProxy, MAVSDK, rerun-sdk)
# against fc-sitl and gcs, and the dashboard in headless Chromium.
# Needs Debian's socat, chromium and qemu-system-arm (.ci/run installs them).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }
# The free disk when the run ends, for a failed link or write.
trap 'df -h . | tail -1' EXIT

step "format"
cargo fmt --all -- --check
step "clippy (warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings
step "crate boundaries: gcs links neither the simulator nor its plotting, solver or optimiser crates"
gcs_tree=$(cargo tree -p gcs -e normal --prefix none)
if grep -E '^(sim|plotters|osqp|cobyla) v' <<<"$gcs_tree"; then
    echo "gcs depends on the crates above; it must use fc's frame decoder and common only" >&2
    exit 1
fi
step "no_std builds for the Arduino Due target (thumbv7m-none-eabi)"
cargo build -p common --target thumbv7m-none-eabi
cargo build -p fc --target thumbv7m-none-eabi
step "firmware: the Arduino Due and QEMU (mps2-an385) binaries, their lints and sizes"
firmware_clippy() {
    cargo clippy -p fc --profile firmware --target thumbv7m-none-eabi --no-default-features --features "$1" \
        --bin "$2" -- -D warnings
}
firmware_clippy due fc-due
firmware_clippy qemu fc-qemu
firmware_clippy qemu fc-qemu-bench
cargo fw-due
cargo fw-qemu
cargo fw-qemu-bench
target="${CARGO_TARGET_DIR:-$PWD/target}"
firmware="$target/thumbv7m-none-eabi/firmware"
# The budget: 128 KB of flash and 48 KB of static RAM (the Due has 512 and 96).
python3 tests/fw_size.py "$firmware/fc-due" --flash-max 131072 --ram-max 49152
python3 tests/fw_size.py "$firmware/fc-qemu" --flash-max 131072 --ram-max 49152
# The frame decoder on the target, under QEMU -icount (deterministic): at most
# 200 instructions per byte of any stream, so a 115200-baud link of garbage
# costs the Due under 3 %.
python3 tests/bench/decoder_icount.py "$firmware/fc-qemu-bench" --max 200
step "unit and integration tests"
cargo test --workspace
step "fuzzing: every target of fc and gcs for a bounded time from the committed corpus (cargo fuzz, libFuzzer)"
bash tests/fuzz.sh "${FUZZ_SECONDS:-20}"
# The end-to-end tests use the same (debug) binaries: no second build.
cargo build --workspace --bins
export FC_SITL="$target/debug/fc-sitl" GCS="$target/debug/gcs" FC_QEMU="$firmware/fc-qemu"

step "Python venv with the pinned clients (tests/python/requirements.txt)"
requirements=tests/python/requirements.txt
want=$(sha256sum "$requirements" | cut -d' ' -f1)
if [[ ! -x .venv/bin/python || "$(cat .venv/requirements.sha256 2>/dev/null)" != "$want" ]]; then
    python3 -m venv --clear .venv
    .venv/bin/pip install --quiet -r "$requirements"
    echo "$want" >.venv/requirements.sha256
fi
step "the firmware's cycle on QEMU -icount (deterministic instruction counts), within budget"
# About 5 % above what each law costs today: a regression fails the build.
.venv/bin/python tests/bench/fil_cycles.py --firmware "$FC_QEMU" --fc-sitl "$FC_SITL" --windows 3 \
    --budget pole-placement=30300,lqr=30100,tvlqr=127700,pid=32300,robust-lqr=31800
step "end-to-end tests against fc-sitl, gcs and the firmware on QEMU (pymavlink, MAVProxy, MAVSDK, rerun, socat)"
.venv/bin/python -m pytest -q --durations=15 tests/python

step "the dashboard in headless Chromium (playwright-core)"
(cd tests/browser && npm ci --no-audit --no-fund --silent)
PYTHON="$PWD/.venv/bin/python" node --test tests/browser/dashboard.test.mjs

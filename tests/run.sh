#!/usr/bin/env bash
# All of Vetor's tests: formatting, lints, the firmware-target builds, the
# Rust unit and integration tests, and the Python end-to-end tests against
# the SITL vehicle.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "format"
cargo fmt --all -- --check
step "clippy (warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings
step "no_std builds for the Arduino Due target (thumbv7m-none-eabi)"
cargo build -p common --target thumbv7m-none-eabi
cargo build -p fc --no-default-features --target thumbv7m-none-eabi
step "unit and integration tests"
cargo test --workspace
step "end-to-end tests against fc-sitl (Python: pymavlink, MAVProxy)"
cargo build --release -p fc --bin fc-sitl
requirements=tests/python/requirements.txt
want=$(sha256sum "$requirements" | cut -d' ' -f1)
if [[ ! -x .venv/bin/python || "$(cat .venv/requirements.sha256 2>/dev/null)" != "$want" ]]; then
    python3 -m venv --clear .venv
    .venv/bin/pip install --quiet -r "$requirements"
    echo "$want" >.venv/requirements.sha256
fi
FC_SITL="$PWD/target/release/fc-sitl" .venv/bin/python -m pytest -q tests/python

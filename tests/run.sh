#!/usr/bin/env bash
# All of Vetor's tests: formatting, lints, the firmware-target builds, the
# Rust unit and integration tests.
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

#!/usr/bin/env bash
# A mutation check of the control core with cargo-mutants (from the crate
# registry: `cargo install cargo-mutants --locked`): the design code, the
# control laws, the commander and the mixer, against the Rust tests that
# drive them. The whole scope is about 1,400 mutants (7 hours on 2 cores), so
# it runs a round-robin shard: `bash tests/mutants.sh 0/20` takes about 25
# minutes here. Each mutant's failing tests are kept (--no-fail-fast), so a
# caught mutant shows which tests caught it. Results in mutants.out/ (or $OUT):
# caught.txt, missed.txt, unviable.txt, timeout.txt.
set -euo pipefail
cd "$(dirname "$0")/.."

shard="${1:-0/20}"
out="${OUT:-$PWD}"
cargo mutants --version >/dev/null
exec cargo mutants --shard "$shard" --sharding round-robin -j 1 \
    --file 'common/src/design/*.rs' --file fc/src/mixer.rs \
    --file 'fc/src/commander/*.rs' --file 'fc/src/control/*.rs' \
    --test-package common,fc --output "$out" \
    -- --no-fail-fast --lib --test plant --test fly --test safety --test vehicle_mavlink --test design_cli \
    --test failsafe_timing --test input_directions --test step_prediction --test tilt_servos

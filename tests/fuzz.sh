#!/usr/bin/env bash
# Fuzz every target of fc (fc/fuzz) and gcs (gcs/fuzz) for SECONDS each
# (default 30) with libFuzzer (cargo fuzz), on the nightly toolchain
# already installed: nothing is downloaded. Fails on the first crash,
# timeout or leak; the input is left in CRATE/fuzz/artifacts/TARGET/
# (replay it with `cargo +nightly fuzz run TARGET FILE` in CRATE/fuzz, then
# add it to CRATE/tests/fuzz_regressions/TARGET/ once fixed).
#
# The committed corpus (CRATE/fuzz/corpus/TARGET) is read, not written: new
# inputs go to a scratch directory, so a run leaves the tree clean. To grow
# a corpus, fuzz into it and minimise it: `cargo +nightly fuzz run TARGET`,
# then `cargo +nightly fuzz cmin TARGET`.
#
# Builds without a sanitizer (`-s none`: the code fuzzed has no `unsafe`)
# and with debug assertions (`-a`: overflow checks), optimised (`-O`).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${1:-30}"
toolchain="${FUZZ_TOOLCHAIN:-nightly}"

# Never download a toolchain (rustup >= 1.28 reads this), and say why if it is missing.
export RUSTUP_AUTO_INSTALL=0
if ! rustup toolchain list | grep -q "^${toolchain}[-[:space:]]"; then
    echo "fuzz: no '$toolchain' toolchain installed (rustup toolchain list); not downloading one" >&2
    exit 1
fi
if ! cargo "+$toolchain" fuzz --version >/dev/null 2>&1; then
    echo "fuzz: cargo-fuzz is missing: cargo install cargo-fuzz --locked" >&2
    exit 1
fi

flags=(-O -a -s none)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for crate in fc gcs; do
    (
        cd "$crate/fuzz"
        cargo "+$toolchain" fuzz build "${flags[@]}"
        for t in $(cargo "+$toolchain" fuzz list); do
            echo "== fuzz $crate $t for ${seconds}s"
            mkdir -p "$scratch/$crate-$t" "corpus/$t" "artifacts/$t"
            cargo "+$toolchain" fuzz run "${flags[@]}" "$t" "$scratch/$crate-$t" "corpus/$t" -- \
                -max_total_time="$seconds" -max_len=4096 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
        done
    )
done

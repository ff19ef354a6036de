#!/usr/bin/env bash
# A short run of every fuzz target (CI: 20 seconds each), from the seeds in fuzz/seeds/.
# Skipped, with a line saying so, when the nightly toolchain or cargo-fuzz is missing (cargo-fuzz
# is installed when only it is missing). Usage: fuzz/smoke.sh [SECONDS]. Long runs: README,
# "Fuzzing", and MEASUREMENTS.md for their figures.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-20}"
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "skipped: fuzz smoke runs (no nightly toolchain: rustup toolchain install nightly)"
  exit 0
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  cargo install --locked cargo-fuzz >/dev/null 2>&1 || { echo "skipped: fuzz smoke runs (cannot install cargo-fuzz)"; exit 0; }
fi
targets=$(cargo +nightly fuzz list)
cargo +nightly fuzz build -O >/dev/null
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for t in $targets; do
  mkdir -p "$work/$t"
  seeds="fuzz/seeds/$t"
  [ -d "$seeds" ] || seeds="tests/data/parse"
  # A failure stops here with the crashing input named by libFuzzer (artifact in fuzz/artifacts/).
  cargo +nightly fuzz run -O "$t" "$work/$t" "$seeds" -- \
    -max_total_time="$secs" -rss_limit_mb=2048 -timeout=2 -max_len=8192 -detect_leaks=0 -print_final_stats=1 2>"$work/$t.log" ||
    { tail -40 "$work/$t.log"; echo "fuzz smoke: target $t failed"; exit 1; }
  echo "fuzz smoke: $t: $(grep -o 'stat::number_of_executed_units: *[0-9]*' "$work/$t.log" | grep -o '[0-9]*$') executions in ${secs} s, no finding"
done

#!/usr/bin/env bash
# A long fuzz run of one target (MEASUREMENTS.md, "Reliability"): until 5 M executions or
# 60 CPU minutes (a watchdog stops it by SIGINT, so libFuzzer prints its final figures),
# under nice, with the memory and time limits of issue 38. The working corpus is
# fuzz/corpus/TARGET (the seeds join it), findings go to fuzz/artifacts/TARGET/.
#   fuzz/long.sh TARGET [CPU_SECONDS] [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
t="$1"; cpu_max="${2:-3600}"; runs="${3:-5000000}"
mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t" fuzz/logs
log="fuzz/logs/$t.log"
# Image decoders may expand their input up to imageio::MAX_EXPANSION times (a 64 KiB JPEG
# can ask for 70 MB of pixels, seconds of honest work under AddressSanitizer): their inputs
# are kept to 8 KiB so that -timeout=2 finds hangs, not large images.
case "$t" in texture|tile|diff_image) max_len=8192 ;; *) max_len=65536 ;; esac
bin="fuzz/target/x86_64-unknown-linux-gnu/release/$t"
[ -x "$bin" ] || cargo +nightly fuzz build -O "$t"
nice -n 19 "$bin" "fuzz/corpus/$t" "fuzz/seeds/$t" -runs="$runs" -rss_limit_mb=2048 -timeout=2 -max_len="$max_len" \
  -detect_leaks=0 -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" >"$log" 2>&1 &
pid=$!
tick=$(getconf CLK_TCK)
used=0
while kill -0 $pid 2>/dev/null; do
  sleep 5
  if read -r ut st < <(awk '{print $14, $15}' /proc/$pid/stat 2>/dev/null); then used=$(( (ut + st) / tick )); fi
  if [ "$used" -ge "$cpu_max" ]; then kill -INT $pid; fi
done
wait $pid || true
execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || true)
echo "$t: executions ${execs:-?}, CPU ${used} s; last line: $(grep -E '^#[0-9]+' "$log" | tail -1)" | tee -a fuzz/logs/summary.txt

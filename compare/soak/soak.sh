#!/usr/bin/env bash
# Interrupt soak (issue 38; not in CI, a few minutes): runs compare/soak/soak.toml once
# cleanly, then again under SIGINTs at random moments, resuming after each, until it
# completes (at most MAX_RUNS tries), and checks that the two results.json hold the same
# records, times aside. Prints the interrupts and their exit statuses.
#   compare/soak/soak.sh [BICLUSTER] [MAX_RUNS]
set -euo pipefail
cd "$(dirname "$0")"
bc="${1:-../../target/release/bicluster}"
max="${2:-400}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
start=$(date +%s)
"$bc" compare soak.toml --quiet --out "$work/clean" >/dev/null
clean_s=$(( $(date +%s) - start ))
runs=0; stops=0; done=0; statuses=""
while [ $runs -lt "$max" ]; do
  runs=$((runs + 1))
  "$bc" compare soak.toml --quiet --out "$work/soak" >"$work/out" 2>&1 &
  pid=$!
  # A random moment within the first 1.5 s of the run.
  sleep "0.$(printf '%03d' $((RANDOM % 1000)))"
  [ $((RANDOM % 2)) = 0 ] && sleep 0.5
  kill -INT $pid 2>/dev/null || true
  set +e; wait $pid; st=$?; set -e
  statuses="$statuses $st"
  if [ $st = 0 ]; then done=1; break; fi
  if [ $st != 130 ]; then echo "run $runs: exit $st"; cat "$work/out"; exit 1; fi
  stops=$((stops + 1))
  left=$(find "$work/soak" -name '.*.tmp-*' | wc -l)
  [ "$left" = 0 ] || { echo "run $runs: $left temporary files left"; find "$work/soak" -name '.*.tmp-*'; exit 1; }
done
[ $done = 1 ] || { echo "not finished after $runs runs"; exit 1; }
python3 - "$work/clean/results.json" "$work/soak/results.json" <<'PY'
import json, sys
def recs(p):
    out = []
    for r in json.load(open(p))["records"]:
        out.append({k: v for k, v in r.items() if not ("seconds" in k or k.startswith("gather_") or k == "counters")})
    return out
a, b = recs(sys.argv[1]), recs(sys.argv[2])
assert len(a) == len(b) == 100, (len(a), len(b))
diff = [x["key"] for x, y in zip(a, b) if x != y]
assert not diff, diff
print(f"records: {len(a)} in both, identical but for times")
PY
echo "clean run: ${clean_s} s; soak: $runs runs, $stops stopped by SIGINT (exit 130), the last one completed; exit statuses:$statuses"
echo "total $(( $(date +%s) - start )) s"

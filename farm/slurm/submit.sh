#!/usr/bin/env bash
# Renders one frame as a Slurm job array: the VPL set first (one job), then one array task per
# tile (--dependency=afterok on the VPL job), then the merge (afterok on the whole array).
#
#   farm/slurm/submit.sh --tiles N --integrator NAME --out FRAME.exr [options] SCENE.pbrt [-- RENDER ARGS]
#
# Options:
#   --tiles N            tiles (array tasks); bicluster picks the near-square grid
#   --integrator NAME    path, direct, vpl, pbgi or bidir (path and direct need no VPL set)
#   --out FRAME.exr      the merged frame
#   --set NAME=VALUE     integrator parameter, for the VPL job and every tile (repeatable)
#   --seed S             seed, for the VPL job and every tile
#   --spp N, --resolution WxH   passed to every tile
#   --cpus N             CPUs per task (bicluster --nthreads), default 1
#   --workdir DIR        VPL file, tiles and logs (default: FRAME.exr's directory/FRAME.farm)
#   --bicluster PATH     the binary (default: bicluster on PATH, else this checkout's release build)
#   --sbatch OPTION      extra sbatch option for every job, e.g. --sbatch --partition=render (repeatable)
#   --wait SECONDS       wait for the frame, then check every job's final state; exit 1 unless all
#                        COMPLETED (sbatch --wait is not enough: it returns 0 for a job cancelled
#                        because its dependency failed)
# Anything after -- goes to every tile's `bicluster render`.
# Prints the job ids; the jobs' output goes to WORKDIR/logs/.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)

die() {
  echo "submit.sh: $*" >&2
  exit 2
}

tiles= integrator= out= seed= spp= resolution= cpus=1 workdir= bicluster= wait=
sets=() sbatch_extra=() render_extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --tiles) tiles=${2:?--tiles needs N}; shift 2 ;;
    --integrator) integrator=${2:?--integrator needs a name}; shift 2 ;;
    --out) out=${2:?--out needs a file}; shift 2 ;;
    --set) sets+=(--set "${2:?--set needs NAME=VALUE}"); shift 2 ;;
    --seed) seed=${2:?--seed needs a number}; shift 2 ;;
    --spp) spp=${2:?--spp needs a number}; shift 2 ;;
    --resolution) resolution=${2:?--resolution needs WxH}; shift 2 ;;
    --cpus) cpus=${2:?--cpus needs a number}; shift 2 ;;
    --workdir) workdir=${2:?--workdir needs a directory}; shift 2 ;;
    --bicluster) bicluster=${2:?--bicluster needs a path}; shift 2 ;;
    --sbatch) sbatch_extra+=("${2:?--sbatch needs an option}"); shift 2 ;;
    --wait) wait=${2:?--wait needs seconds}; shift 2 ;;
    --) shift; render_extra=("$@"); break ;;
    -*) die "unknown option $1" ;;
    *) [ -z "${scene:-}" ] || die "two scenes: $scene and $1"; scene=$1; shift ;;
  esac
done
[ -n "${scene:-}" ] || die "no scene (usage: submit.sh --tiles N --integrator NAME --out FRAME.exr SCENE.pbrt)"
[ -f "$scene" ] || die "$scene: no such scene file"
[[ "$tiles" =~ ^[1-9][0-9]*$ ]] || die "--tiles N is required (a positive integer)"
[ -n "$integrator" ] || die "--integrator is required"
[ -n "$out" ] || die "--out FRAME.exr is required"
[[ "$cpus" =~ ^[1-9][0-9]*$ ]] || die "--cpus $cpus: not a positive integer"
[ -z "$wait" ] || [[ "$wait" =~ ^[1-9][0-9]*$ ]] || die "--wait $wait: not a positive number of seconds"
command -v sbatch >/dev/null || die "sbatch not found (is this a Slurm submit host?)"

if [ -z "$bicluster" ]; then
  bicluster=$(command -v bicluster || true)
  [ -n "$bicluster" ] || bicluster="$here/../../target/release/bicluster"
fi
[ -x "$bicluster" ] || die "$bicluster: not an executable (build it: cargo build --release, or pass --bicluster)"
# The jobs run elsewhere (another directory, another node): absolute paths only.
abs() { echo "$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"; }
bicluster=$(abs "$bicluster")
scene=$(abs "$scene")
mkdir -p "$(dirname "$out")"
out=$(abs "$out")
[ -n "$workdir" ] || workdir="${out%.*}.farm"
mkdir -p "$workdir/tiles" "$workdir/logs"
workdir=$(cd "$workdir" && pwd)

common=("${sets[@]}")
[ -z "$seed" ] || common+=(--seed "$seed")
render_args=(--integrator "$integrator" "${common[@]}")
[ -z "$spp" ] || render_args+=(--spp "$spp")
[ -z "$resolution" ] || render_args+=(--resolution "$resolution")
sb=(sbatch --parsable --chdir "$workdir" --cpus-per-task "$cpus" "${sbatch_extra[@]}")

# 1. The VPL set (VPL integrators only): written once, read by every tile.
dep=()
vpl_job=
case "$integrator" in
  path | direct | directlighting) ;;
  *)
    vplfile="$workdir/frame.vpl"
    vpl_job=$("${sb[@]}" --job-name bc-vpls -o "$workdir/logs/vpls-%j.out" \
      "$here/task.sh" vpls "$bicluster" "$scene" "$vplfile" --integrator "$integrator" "${common[@]}")
    vpl_job=${vpl_job%%;*}
    dep=(--dependency "afterok:$vpl_job")
    render_args+=(--vpls "$vplfile")
    ;;
esac
# 2. One array task per tile.
tile_job=$("${sb[@]}" "${dep[@]}" --job-name bc-tile --array "0-$((tiles - 1))" -o "$workdir/logs/tile-%A_%a.out" \
  "$here/task.sh" tile "$bicluster" "$scene" "$tiles" "$workdir/tiles" "${render_args[@]}" "${render_extra[@]}")
tile_job=${tile_job%%;*}
# 3. The merge, once every tile succeeded.
merge_job=$("${sb[@]}" --dependency "afterok:$tile_job" --job-name bc-merge -o "$workdir/logs/merge-%j.out" \
  "$here/task.sh" merge "$bicluster" "$tiles" "$workdir/tiles" "$out")
merge_job=${merge_job%%;*}
echo "vpls ${vpl_job:-none} tiles $tile_job merge $merge_job workdir $workdir"

[ -n "$wait" ] || exit 0
jobs=$merge_job,$tile_job${vpl_job:+,$vpl_job}
deadline=$((SECONDS + wait))
while :; do
  states=$(squeue -h -t all -j "$jobs" -o '%i %T' 2>/dev/null || true)
  if ! grep -qvE ' (COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|PREEMPTED|BOOT_FAIL|DEADLINE)$' <<<"$states"; then
    break
  fi
  if [ "$SECONDS" -ge "$deadline" ]; then
    echo "submit.sh: the frame is not done after $wait s; jobs:" >&2
    echo "$states" >&2
    exit 1
  fi
  sleep 1
done
bad=$(grep -v ' COMPLETED$' <<<"$states" || true)
if [ -n "$bad" ] || [ ! -f "$out" ]; then
  echo "submit.sh: the frame failed; jobs not COMPLETED:" >&2
  echo "${bad:-(none listed; but $out is missing)}" >&2
  echo "logs: $workdir/logs/" >&2
  tail -n 5 "$workdir"/logs/*.out >&2 || true
  exit 1
fi
echo "done: $out"

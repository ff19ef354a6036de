#!/usr/bin/env bash
# One step of a tiled frame, run by Slurm (submit.sh submits it three ways):
#   task.sh vpls  BICLUSTER SCENE VPLFILE [vpls args...]      the shared VPL set
#   task.sh tile  BICLUSTER SCENE N TILEDIR [render args...]  tile $SLURM_ARRAY_TASK_ID of N
#   task.sh merge BICLUSTER N TILEDIR FRAME                   the whole frame
# Every output is written under a temporary name and renamed by bicluster itself, so a task
# that dies leaves no half-written file for the next step to take.
set -euo pipefail
mode=$1
shift
bicluster=$1
shift
# One thread per CPU Slurm gave the task (1 when it says nothing).
threads=${SLURM_CPUS_PER_TASK:-1}
case "$mode" in
  vpls)
    scene=$1 out=$2
    shift 2
    exec "$bicluster" vpls "$scene" --out "$out" --nthreads "$threads" "$@"
    ;;
  tile)
    scene=$1 n=$2 dir=$3
    shift 3
    i=${SLURM_ARRAY_TASK_ID:?"task.sh tile runs as an array task (sbatch --array)"}
    exec "$bicluster" render "$scene" --tile "$i/$n" --nthreads "$threads" --quiet \
      --outfile "$dir/tile-$i.exr" "$@"
    ;;
  merge)
    n=$1 dir=$2 frame=$3
    tiles=()
    for ((i = 0; i < n; i++)); do tiles+=("$dir/tile-$i.exr"); done
    exec "$bicluster" merge "${tiles[@]}" --out "$frame"
    ;;
  *)
    echo "task.sh: unknown step \"$mode\" (vpls, tile or merge)" >&2
    exit 2
    ;;
esac

#!/usr/bin/env bash
# Side-by-side whole-process timings of bicluster and a pbrt-v3 binary that you built yourself
# (this repository does not build pbrt-v3). Runs the two alternately, A B A B ..., and prints the
# median wall time, peak memory and the ratio bicluster / pbrt-v3 of each case:
#   load:<scene>  parse + build + BVH (pbrt-v3 renders a 1x1 film at 1 spp; bicluster runs `info`)
#   path:cornell  ../shared/scenes/cornell-box/zz-bench-path.pbrt (128x128, 64 spp, maxdepth 5)
#
# usage: compare/side-by-side.sh PBRT_BINARY [RUNS=5] [CASE ...]
#   e.g. compare/side-by-side.sh ~/pbrt-v3/build/pbrt 5 load:sanmiguel path:cornell
# BIC_INFO_ARGS adds options to bicluster's `info` in load cases, e.g. BIC_INFO_ARGS="--bvh binned".
# Needs /usr/bin/time and a release build (cargo build --release). Writes only to a temp dir.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
pbrt=${1:?usage: compare/side-by-side.sh PBRT_BINARY [RUNS] [CASE ...]}
runs=${2:-5}
shift $(( $# >= 2 ? 2 : 1 ))
bic="$top/target/release/bicluster"
scenes="$top/../shared/scenes"
[ -x "$bic" ] || { echo "error: $bic missing: run cargo build --release" >&2; exit 1; }
[ -x "$pbrt" ] || { echo "error: $pbrt is not an executable" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

declare -A main=( [cornell-box]=cornell-box.pbrt [bunny]=bunny.pbrt [sponza]=sponza.pbrt
  [sibenik]=sibenik.pbrt [conference]=conference.pbrt [sanmiguel]=sanmiguel-staged.pbrt
  [room]=room-path.pbrt )
cases=("$@")
if [ ${#cases[@]} -eq 0 ]; then
  cases=(load:cornell-box load:bunny load:sponza load:sibenik load:conference load:sanmiguel load:room path:cornell)
fi

# One run: prints "wall_seconds peak_kib".
measure() { /usr/bin/time -f '%e %M' -o "$tmp/t" "$@" >/dev/null 2>&1 || true; cat "$tmp/t"; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

printf '%-18s %10s %10s %10s %10s %8s\n' case bic_wall pbrt_wall bic_MiB pbrt_MiB ratio
for c in "${cases[@]}"; do
  kind=${c%%:*}; name=${c#*:}
  case $kind in
    load)
      f=${main[$name]:?unknown scene $name}
      # A copy of the scene folder whose main file asks for a 1x1 film and 1 spp, so that pbrt-v3
      # does nothing but load; relative paths still resolve against the copy's main directory.
      cp -r "$scenes/$name" "$tmp/$name"; chmod -R u+w "$tmp/$name"
      sed -i -E 's/("integer (x|y)resolution" *)\[? *[0-9]+ *\]?/\1[ 1 ]/; s/("integer pixelsamples" *)\[? *[0-9]+ *\]?/\1[ 1 ]/' "$tmp/$name/$f"
      dir="$tmp/$name"
      read -r -a extra <<< "${BIC_INFO_ARGS:-}"
      a=(env -C "$dir" "$bic" info "${extra[@]}" "$f")
      b=(env -C "$dir" "$pbrt" --nthreads 2 --quiet --outfile "$tmp/out.pfm" "$f") ;;
    path)
      dir="$scenes/cornell-box"
      a=(env -C "$dir" "$bic" zz-bench-path.pbrt --quiet --nthreads 2 --outfile "$tmp/a.pfm")
      b=(env -C "$dir" "$pbrt" --nthreads 2 --quiet --outfile "$tmp/b.pfm" zz-bench-path.pbrt) ;;
    *) echo "unknown case $c" >&2; exit 2 ;;
  esac
  "${a[@]}" >/dev/null 2>&1 || true; "${b[@]}" >/dev/null 2>&1 || true   # warm-up
  : > "$tmp/a"; : > "$tmp/b"
  for _ in $(seq "$runs"); do measure "${a[@]}" >> "$tmp/a"; measure "${b[@]}" >> "$tmp/b"; done
  aw=$(cut -d' ' -f1 "$tmp/a" | median); bw=$(cut -d' ' -f1 "$tmp/b" | median)
  am=$(cut -d' ' -f2 "$tmp/a" | median); bm=$(cut -d' ' -f2 "$tmp/b" | median)
  awk -v c="$c" -v aw="$aw" -v bw="$bw" -v am="$am" -v bm="$bm" \
    'BEGIN { printf "%-18s %10s %10s %10.1f %10.1f %8.2f\n", c, aw, bw, am / 1024, bm / 1024, (bw > 0 ? aw / bw : 0) }'
done

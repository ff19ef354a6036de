#!/usr/bin/env python3
"""The cost of tiling (issue 24): renders each scene's frame as 1, 4, 16 and 64 tiles, each
tile its own `bicluster render --tile I/N --vpls FILE` process, one after another on this
machine, and merges them. Prints (and writes report-data.json):
  - the VPL file: generation time, size, load time (render's "vpl file" stage);
  - per tile count: total CPU time and total wall time of the tile processes, the longest
    tile (a farm's critical path when every tile has its own node), the per-process
    overhead (scene load, BVH, scene hash);
  - the merged frame against the 1-tile frame (the single-process frame): pixels that differ,
    relative mean absolute difference, relMSE (bicluster diff).

    compare/reports/farm/run.py [--bicluster target/release/bicluster] [--scenes DIR] [--out DIR]

Tiles run with --nthreads 1 so that CPU time is the work, not thread spin; one heavy job at a
time (the build machine has 2 shared cores).
"""
import argparse, json, os, resource, subprocess, sys, tempfile, time

SCENES = [("San Miguel (staged subset)", "sanmiguel/sanmiguel-staged.pbrt"), ("Sponza", "sponza/sponza.pbrt")]
# Small frames: the point is the cost of tiling, not the image.
FRAME = ["--resolution", "256x160", "--spp", "2", "--seed", "1"]
VPLS = ["--set", "nvpls=100000"]
INTEGRATORS = ["pbgi", "bidir"]
COUNTS = [1, 4, 16, 64]


def timed(cmd):
    """Runs cmd; returns (wall s, CPU s of the child, stderr). Fails loudly."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p.stderr


def stages(path):
    with open(path) as f:
        return {s["stage"]: s["seconds"] for s in json.load(f)["stages"]}


def main():
    ap = argparse.ArgumentParser()
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.normpath(os.path.join(here, "../../.."))
    ap.add_argument("--bicluster", default=os.path.join(root, "target/release/bicluster"))
    ap.add_argument("--scenes", default=os.path.normpath(os.path.join(root, "../shared/scenes")))
    ap.add_argument("--out", default=here)
    a = ap.parse_args()
    b = a.bicluster
    data = {"frame": FRAME, "vpls": VPLS, "scenes": []}
    with tempfile.TemporaryDirectory() as tmp:
        for label, rel in SCENES:
            scene = os.path.join(a.scenes, rel)
            sd = {"scene": label, "file": rel, "integrators": []}
            for integ in INTEGRATORS:
                vf = os.path.join(tmp, f"{integ}.vpl")
                wall, cpu, _ = timed([b, "vpls", scene, "--integrator", integ, "--out", vf, "--quiet", "--seed", "1", *VPLS])
                ind = {"integrator": integ, "vpl_file": {"generate_wall_s": wall, "generate_cpu_s": cpu, "bytes": os.path.getsize(vf)}, "tiles": []}
                single = None
                for n in COUNTS:
                    tiles, walls, cpus, overhead, load = [], [], [], [], []
                    for i in range(n):
                        t = os.path.join(tmp, f"{integ}-{n}-{i}.exr")
                        st = os.path.join(tmp, "stats.json")
                        wall, cpu, _ = timed([b, "render", scene, "--integrator", integ, *VPLS, *FRAME, "--vpls", vf, "--tile", f"{i}/{n}",
                                              "--nthreads", "1", "--quiet", "--stats", st, "--outfile", t])
                        s = stages(st)
                        walls.append(wall)
                        cpus.append(cpu)
                        overhead.append(sum(s.get(k, 0.0) for k in ("parse", "build", "bvh", "scene hash", "vpl file")))
                        load.append(s.get("vpl file", 0.0))
                        tiles.append(t)
                    frame = os.path.join(tmp, f"{integ}-{n}.exr")
                    mwall, _, _ = timed([b, "merge", "--quiet", "--out", frame, *tiles])
                    row = {"n": n, "cpu_s": sum(cpus), "wall_s": sum(walls), "longest_tile_s": max(walls), "overhead_s": sum(overhead),
                           "vpl_load_s_mean": sum(load) / n, "merge_wall_s": mwall}
                    if single is None:
                        single = frame
                    else:
                        d = json.loads(subprocess.run([b, "diff", frame, single, "--json"], stdout=subprocess.PIPE, text=True, check=True).stdout)["metrics"]
                        row["vs_single"] = {k: d[k] for k in ("relmse", "mae", "max_abs", "rel_mean_diff")}
                        # Pixels that differ at all (bit for bit).
                        row["vs_single"]["bit_identical"] = d["max_abs"] == 0.0
                    ind["tiles"].append(row)
                    print(f"{label:28} {integ:6} {n:3} tiles: CPU {row['cpu_s']:7.2f} s, wall {row['wall_s']:7.2f} s, longest tile {row['longest_tile_s']:5.2f} s, "
                          f"per-process overhead {row['overhead_s']:6.2f} s" + (f", vs single {row['vs_single']}" if "vs_single" in row else ""), flush=True)
                sd["integrators"].append(ind)
            data["scenes"].append(sd)
    with open(os.path.join(a.out, "report-data.json"), "w") as f:
        json.dump(data, f, indent=1)


main()

"""Large and hierarchical inputs: an OME-Zarr cell segmentation and an Allen-like BrainGlobe atlas.

    .venv/bin/python benchmarks/omezarr.py [--cells N] [--shape Z Y X] [--keep DIR] [--repeat 3]

1. OME-Zarr: a generated 1024 x 1024 x 512 label image (uint32, 2 GB in memory) with 20,000
   cells, chunked 64^3 on disk (benchmarks/atlas_inputs.py writes it slab by slab); the whole
   ``label-volumes convert`` command: wall time and peak memory (max RSS). Goal: < 2 GB.
2. Allen-like: a classic BrainGlobe folder, 528 x 320 x 456 voxels (Allen CCF at 25 um) with
   1,200 structures under 109 groups and ids up to 614454277. The floor (a process that reads
   annotation.tiff and counts its labels with numpy) against the ``convert`` command (target:
   within 2.5x), and the scene build (``load_atlas`` of the converted folder in bpy, target
   under 1 s).

Writes benchmarks/results/omezarr.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import write_report

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

#: Runs a command and prints its wall time and max RSS (MB), measured from a fresh parent.
MEASURE = """
import resource, subprocess, sys, time
start = time.perf_counter()
subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)
wall = time.perf_counter() - start
print(wall, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
"""

FLOOR = """
import sys, numpy as np, tifffile
a = tifffile.imread(sys.argv[1] + "/annotation.tiff")
values, counts = np.unique(a, return_counts=True)
print(int(np.count_nonzero(values)))
"""

SCENE = """
import sys, time, bpy
from label_volumes.addon import atlas as atlas_mod
bpy.ops.wm.read_factory_settings(use_empty=True)
start = time.perf_counter()
atlas = atlas_mod.load_atlas(sys.argv[1])
print(time.perf_counter() - start, len(atlas.structures))
"""


def measured(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one command run in its own process."""
    out = subprocess.run([sys.executable, "-c", MEASURE, *cmd], check=True,
                         capture_output=True, text=True).stdout.split()  # fmt: skip
    return float(out[0]), float(out[1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=20000)
    parser.add_argument("--shape", type=int, nargs=3, default=[512, 1024, 1024], help="z y x")
    parser.add_argument("--keep", type=Path, help="generate into (and reuse) this folder")
    parser.add_argument("--repeat", type=int, default=3, help="Allen-like runs (medians)")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="lv-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    gen = [sys.executable, str(ROOT / "benchmarks" / "atlas_inputs.py")]
    cells = work / "cells.ome.zarr"
    if not (cells / "labels" / "cells").is_dir():
        t = time.perf_counter()
        subprocess.run([*gen, "cells", str(cells), "--shape", *map(str, args.shape),
                        "--count", str(args.cells)], check=True)  # fmt: skip
        print(f"generated the cells in {time.perf_counter() - t:.0f} s", flush=True)
    allen = work / "allen"
    if not (allen / "annotation.tiff").is_file():
        subprocess.run([*gen, "allen", str(allen)], check=True)
    lv = str(BIN / "label-volumes")
    cells_s, cells_mb = measured([lv, "convert", str(cells / "labels" / "cells"),
                                  "-o", str(work / "cells_out"), "--force"])  # fmt: skip
    print(f"cells: {cells_s:.1f} s, {cells_mb:.0f} MB", flush=True)
    cells_made = json.loads((work / "cells_out" / "atlas.json").read_text())
    floors, converts = [], []
    for _ in range(args.repeat):  # interleaved: machine noise hits both alike
        floors.append(measured([sys.executable, "-c", FLOOR, str(allen)]))
        converts.append(measured([lv, "convert", str(allen), "-o", str(work / "allen_out"),
                                  "--force"]))  # fmt: skip
    floor_s, floor_mb = statistics.median(f[0] for f in floors), max(f[1] for f in floors)
    allen_s, allen_mb = statistics.median(c[0] for c in converts), max(c[1] for c in converts)
    made = json.loads((work / "allen_out" / "atlas.json").read_text())
    scene = subprocess.run([sys.executable, "-c", SCENE, str(work / "allen_out")], check=True,
                           capture_output=True, text=True).stdout.split()  # fmt: skip
    scene_s, scene_n = float(scene[-2]), int(scene[-1])
    labels = [s["label"] for s in made["structures"]]
    result = {
        "cells_shape_zyx": args.shape, "cells": args.cells,
        "cells_structures_written": len(cells_made["structures"]),
        "cells_convert_s": cells_s, "cells_convert_peak_rss_mb": cells_mb,
        "allen_structures": len(made["structures"]), "allen_groups": len(made["groups"]),
        "allen_max_id": max(labels), "allen_floor_s": floor_s, "allen_floor_peak_mb": floor_mb,
        "allen_convert_s": allen_s, "allen_convert_peak_rss_mb": allen_mb,
        "allen_convert_over_floor": allen_s / floor_s,
        "allen_scene_build_s": scene_s, "allen_scene_objects": scene_n,
        "allen_runs_floor_s": [f[0] for f in floors],
        "allen_runs_convert_s": [c[0] for c in converts],
    }  # fmt: skip
    shape = " x ".join(str(v) for v in reversed(args.shape))
    lines = [
        "# Benchmark: OME-Zarr labels and an Allen-like BrainGlobe atlas",
        "",
        f"Written by `benchmarks/omezarr.py --repeat {args.repeat}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}, 2 CPU cores; Allen-like: medians).",
        "",
        "| measurement | result | target |",
        "| --- | --- | --- |",
        f"| OME-Zarr {shape}, {args.cells:,} cells, chunks 64^3: `convert` | "
        f"{cells_s:.1f} s, {len(cells_made['structures']):,} grids |  |",
        f"| its peak memory (max RSS) | {cells_mb:.0f} MB | < 2000 MB |",
        f"| Allen-like 456 x 320 x 528, {len(labels):,} structures + {len(made['groups'])} "
        f"groups, ids up to {max(labels):,}: floor (read + count) | {floor_s:.2f} s |  |",
        f"| its `convert` | {allen_s:.2f} s = {allen_s / floor_s:.2f}x the floor, "
        f"{allen_mb:.0f} MB | <= 2.5x |",
        f"| scene build (`load_atlas`, {scene_n:,} volume objects) | {scene_s:.2f} s | < 1 s |",
    ]
    write_report("omezarr.md", lines, result)
    print("\n".join(lines[4:11]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

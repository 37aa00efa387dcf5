"""What 100,000 points cost: the sample rendered with and without 100,000 spheres in it.

    .venv/bin/python benchmarks/points.py [--size 800] [--points 100000] [--repeat 3]

Whole processes of ``label-volumes render`` of the sample (``data/``, converted into a private
cache by a first, untimed run), ``final`` preset, the default camera, at ``--size`` px: once
as it is and once with ``--points`` of a CSV of ``--points`` random points, each at a random
labelled voxel of the sample (so inside the atlas, where cells would be) jittered within it,
in 8 groups, at the default radius (1/400 of the atlas's diagonal). The runs alternate, and
each time is the median of ``--repeat`` runs: the whole command's wall time and the time its
summary line reports for the render (scene, points and Cycles). Prints both and their ratios;
the target is at most 2x. Writes nothing into the repository.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample_labels.mha"
COLORS = ROOT / "data" / "sample_colors.txt"
CLI = str(Path(sys.executable).with_name("label-volumes"))
SUMMARY = re.compile(r"rendered \d+ images? in ([0-9.]+) s")
TARGET = 2.0


def write_points(path: Path, count: int, seed: int = 0) -> Path:
    """``count`` random points in the sample's labelled voxels, 8 groups, as a CSV."""
    from label_volumes.convert.readers import read_label_field

    field = read_label_field(SAMPLE)
    ijk = np.argwhere(np.asarray(field.labels) != 0)
    rng = np.random.default_rng(seed)
    chosen = ijk[rng.integers(0, len(ijk), count)] + rng.uniform(-0.5, 0.5, (count, 3))
    xyz = field.world_of(chosen)
    groups = rng.integers(0, 8, count)
    with path.open("w", encoding="utf-8") as fh:
        fh.write("x,y,z,group\n")
        fh.writelines(f"{x:.4f},{y:.4f},{z:.4f},cells {g}\n" for (x, y, z), g in
                      zip(xyz, groups, strict=True))  # fmt: skip
    return path


def render(out: Path, size: int, env: dict, *extra: str) -> tuple[float, float]:
    """(the command's wall time, the render time its summary reports) of one render."""
    cmd = [CLI, "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
           "--size", str(size), str(size), "--preset", "final", *extra]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    found = SUMMARY.search(done.stdout)
    return wall, float(found.group(1)) if found else float("nan")


def main() -> None:
    """Run the comparison and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=800)
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="lv-points-bench.") as tmp:
        work = Path(tmp)
        env = {**os.environ, "LABEL_VOLUMES_CACHE": str(work / "cache")}
        cells = write_points(work / "cells.csv", args.points)
        with_points = ("--points", str(cells))
        render(work / "warm.png", 32, env, *with_points)  # converts the sample, reads nothing
        runs: dict[str, list[tuple[float, float]]] = {"without": [], "with": []}
        for _ in range(args.repeat):
            runs["without"].append(render(work / "a.png", args.size, env))
            runs["with"].append(render(work / "b.png", args.size, env, *with_points))
    wall = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
    rendering = {k: statistics.median(r[1] for r in v) for k, v in runs.items()}
    print(f"sample at {args.size} px, final, median of {args.repeat} runs each")
    for name, times in (("whole command", wall), ("render (summary line)", rendering)):
        ratio = times["with"] / times["without"]
        verdict = "within" if ratio <= TARGET else "over"
        print(
            f"  {name}: without points {times['without']:.2f} s, with {args.points:,} points "
            f"{times['with']:.2f} s, ratio {ratio:.2f}x ({verdict} the {TARGET:g}x target)"
        )


if __name__ == "__main__":
    main()

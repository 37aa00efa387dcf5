"""Lit shading's cost and look: fast lit (the light grid) against emission and path tracing.

    .venv/bin/python benchmarks/lit.py [--repeat N] [--size 800] [--skip-traced-800]

All measured in one run, whole processes of ``label-volumes render`` on the seed's scene
(its camera and clip plane, opacity 0.25 per 1 mm, white world, the default sun), label field
already converted:

- at ``--size`` px, ``final``: emission; ``--shading lit`` with its light grid already in
  the render cache (warm) and built in the run (cold: the grid's files removed first); and
  ``--shading lit-traced`` once (today's path-traced look, 8 samples; about 3 minutes at
  800 px here: ``--skip-traced-800`` leaves it out);
- at 200 px: a 64-sample path-traced lit render (``lit-traced --samples 64``, the reference),
  and the RMSE (8-bit levels) inside the silhouette of fast lit, of the 8-sample lit-traced
  preset and of emission against it; a side-by-side figure (reference | lit | lit-traced 8 |
  emission);
- a 24-frame lit turntable at 400 px in one process: the first frame and the later ones.

Writes benchmarks/results/lit.md and lit_side_by_side.png.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import RESULTS, SEED_COLORS, SEED_SOURCE, missing, write_report
from render_report import read_png, rmse, write_png
from speed import CLI, PY, timed

SPEED = str(Path(__file__).with_name("speed.py"))
SEED_ARGS = ["--camera-position", "-256", "-256", "512", "--camera-focal-point", "0", "0", "255",
             "--camera-view-up", "0.46", "-0.80", "-0.38", "--camera-view-angle", "30",
             "--clip-plane", "0.25", "0.25", "255.25", "0", "0", "-1", "--unit-distance", "1",
             "--preset", "final"]  # fmt: skip


def render_cmd(out: Path, size: int, *extra: str) -> list[str]:
    """``label-volumes render`` of the seed scene to ``out`` at ``size`` px."""
    return [CLI, "render", str(SEED_SOURCE), "--colors", str(SEED_COLORS), "-o", str(out),
            "--size", str(size), str(size), *SEED_ARGS, *extra]  # fmt: skip


def drop_light_grids(cache: Path) -> None:
    """Remove the light grids' files from the render cache (the next lit render builds one)."""
    for path in (cache / "combined").glob("*-lit-*.vdb"):
        path.unlink()


def speed(args: argparse.Namespace, work: Path, env: dict) -> dict:
    """Emission, lit warm and cold, interleaved; lit-traced once."""
    cache = Path(env["LABEL_VOLUMES_CACHE"])
    emission = render_cmd(work / "emission.png", args.size)
    lit = render_cmd(work / "lit.png", args.size, "--shading", "lit")
    timed(emission, env)  # converts into the cache and builds the combined grids
    timed(lit, env)  # and the light grid
    runs: dict[str, list[float]] = {"emission": [], "lit_warm": [], "lit_cold": []}
    for _ in range(args.repeat):
        runs["emission"].append(timed(emission, env))
        runs["lit_warm"].append(timed(lit, env))
        drop_light_grids(cache)
        runs["lit_cold"].append(timed(lit, env))
    if not args.skip_traced_800:
        traced = render_cmd(work / "traced.png", args.size, "--shading", "lit-traced")
        runs["lit_traced"] = [timed(traced, env)]
    return runs


def look(work: Path, env: dict) -> dict:
    """The 200 px renders and their RMSE against the 64-sample path-traced reference."""
    shots = {"reference": ("--shading", "lit-traced", "--samples", "64"),
             "lit": ("--shading", "lit"), "lit_traced_8": ("--shading", "lit-traced"),
             "emission": ()}  # fmt: skip
    images = {}
    for name, extra in shots.items():
        out = work / f"look_{name}.png"
        timed(render_cmd(out, 200, *extra), env)
        images[name] = read_png(out)
    ref = images["reference"]
    inside = np.zeros(ref.shape[:2], bool)
    for img in images.values():
        inside |= img.min(axis=-1) < 247  # any render's silhouette (white background)
    scores = {k: rmse(v, ref, inside) for k, v in images.items() if k != "reference"}
    write_png(RESULTS / "lit_side_by_side.png", np.concatenate(list(images.values()), axis=1))
    return {"rmse_inside_silhouette": scores, "silhouette_pixels": int(inside.sum())}


def turntable(work: Path, env: dict) -> list[float]:
    """Each frame's render time of a 24-frame lit turntable at 400 px, in one process."""
    cmd = [PY, SPEED, "--worker", "turntable", "--size", "400", "--out", str(work / "t.png"),
           "--shading", "lit"]  # fmt: skip
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    import json

    return json.loads(done.stdout.strip().splitlines()[-1])["frames"]


def report(data: dict, size: int, load: float) -> list[str]:
    """The results file's lines."""
    m = {k: statistics.median(v) for k, v in data["runs"].items()}
    frames, scores = data["turntable_400px"], data["look"]["rmse_inside_silhouette"]
    lines = [
        "# Lit shading (benchmarks/lit.py)",
        "",
        f"Load average at the start: {load:.2f} (2 cores). Seed scene, {size} px, `final`, "
        "whole processes, label field cached; medians of the runs below.",
        "",
        "| | time | ratio to emission |",
        "| --- | --- | --- |",
        f"| emission | {m['emission']:.2f} s | 1 |",
        f"| lit, light grid in the cache | {m['lit_warm']:.2f} s "
        f"| {m['lit_warm'] / m['emission']:.2f}x |",
        f"| lit, light grid built | {m['lit_cold']:.2f} s | {m['lit_cold'] / m['emission']:.2f}x |",
    ]
    if "lit_traced" in m:
        lines.append(f"| lit-traced (path-traced, 8 samples) | {m['lit_traced']:.2f} s "
                     f"| {m['lit_traced'] / m['emission']:.2f}x |")  # fmt: skip
    lines += [
        "",
        "RMSE (8-bit levels) inside the silhouette against a 64-sample path-traced lit render, "
        f"200 px: lit {scores['lit']:.1f}, lit-traced 8 samples {scores['lit_traced_8']:.1f}, "
        f"emission {scores['emission']:.1f} (lit_side_by_side.png: reference | lit | "
        "lit-traced 8 | emission).",
        "",
        f"24-frame lit turntable, 400 px, one process: first frame {frames[0]:.2f} s, later "
        f"frames median {statistics.median(frames[1:]):.2f} s (max {max(frames[1:]):.2f} s).",
    ]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--skip-traced-800", action="store_true")
    args = ap.parse_args()
    if missing(SEED_SOURCE):
        return
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="lv-lit-") as tmp:
        work = Path(tmp)
        env = dict(os.environ, LABEL_VOLUMES_CACHE=str(work / "cache"))
        data = {"runs": speed(args, work, env), "look": look(work, env),
                "turntable_400px": turntable(work, env)}  # fmt: skip
    lines = report(data, args.size, load)
    path = write_report("lit.md", lines, {"load_average_1min": load, **data})
    print("\n".join(lines))
    print(f"written: {path.relative_to(RESULTS.parent.parent)}", file=sys.stderr)


if __name__ == "__main__":
    main()

"""Peak memory of a render of many structures: 4,000 cell labels at 300 px.

    .venv/bin/python benchmarks/memory.py [--cells 4000] [--size 300]

A generated OME-Zarr cell segmentation (benchmarks/atlas_inputs.py, ellipsoidal cells in
64 x 256 x 256 um) is converted once, then rendered in one run, each a whole process whose
peak resident memory ``/usr/bin/time`` reports:

- ``label-volumes render ATLAS`` (one combined volume whose detail follows the render's
  pixels: what renders now), emission and lit;
- the same command with the combined volume built from the atlas's own voxels, whatever the
  render's size (what rendered before the detail followed the pixels; ``--worker full``), and
  how far its picture is from the one of blocks;
- the same scene as one volume object per structure, in a process of this script's own
  (``--worker objects``).

Writes benchmarks/results/memory.md and memory_detail.png (the two pictures' centres, 3x).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from atlas_inputs import write_cells
from common import RESULTS, write_report
from speed import CLI, PY


def peak(cmd: list[str], env: dict) -> tuple[float, float]:
    """(peak resident memory in GB, wall seconds) of a whole process; a failure raises."""
    start = time.perf_counter()
    done = subprocess.run(["/usr/bin/time", "-f", "PEAK_KB %M", *cmd], env=env,
                          capture_output=True, text=True)  # fmt: skip
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed: {done.stderr[-2000:]}")
    line = next(x for x in done.stderr.splitlines()[::-1] if x.startswith("PEAK_KB"))
    return int(line.split()[1]) / 1e6, seconds


#: The issue's target for this render (issue 18).
TARGET_GB = 1.5


def picture_gap(a: Path, b: Path) -> dict:
    """RMSE and 99th percentile (0-255) of two renders over the pixels either shows the cells
    in (more than 2 levels from the background, the corner pixel's colour)."""
    import numpy as np
    from PIL import Image

    x = np.asarray(Image.open(a).convert("RGBA"), float)
    y = np.asarray(Image.open(b).convert("RGBA"), float)
    inside = (np.abs(x - x[0, 0]).max(-1) > 2) | (np.abs(y - y[0, 0]).max(-1) > 2)
    diff = np.abs(x - y)[inside]
    return {"rmse": float(np.sqrt(np.mean(diff**2))), "p99": float(np.percentile(diff, 99)),
            "pixels": int(inside.sum())}  # fmt: skip


def side_by_side(a: Path, b: Path, out: Path, zoom: int = 3) -> None:
    """The centre quarter of two renders side by side, each pixel shown ``zoom`` times."""
    from PIL import Image

    crops = []
    for path in (a, b):
        image = Image.open(path).convert("RGB")
        w, h = image.size
        box = (w * 3 // 8, h * 3 // 8, w * 5 // 8, h * 5 // 8)
        crop = image.crop(box)
        crops.append(crop.resize((crop.width * zoom, crop.height * zoom), Image.NEAREST))
    sheet = Image.new("RGB", (crops[0].width * 2 + 8, crops[0].height), "white")
    sheet.paste(crops[0], (0, 0))
    sheet.paste(crops[1], (crops[0].width + 8, 0))
    sheet.save(out)


def full_detail(argv: list[str]) -> int:
    """The render command, the combined volume built from the atlas's own voxels."""
    from label_volumes import cli
    from label_volumes.addon.scene.combined import detail, volume

    volume.detail_factor = lambda scene, root: detail.FULL
    return cli.main(argv)


def worker(atlas: Path, size: int, out: Path) -> None:
    """Render ``atlas`` as one volume object per structure (the combined volume off)."""
    import bpy

    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.render.still import render_still
    from label_volumes.addon.scene.build import place_camera
    from label_volumes.addon.scene.combined import volume as combined

    job = RenderJob(source=atlas, output=out, size=(size, size), preset="final")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.data.scenes[0]
    built = build_scene(job, scene, {})
    place_camera(scene, built, None)
    combined.use_objects(built.root)
    render_still(scene, out)
    print(json.dumps({"structures": len(built.structures)}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=4000)
    ap.add_argument("--size", type=int, default=300)
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--full", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker, args.size, args.out)
        return
    if args.full is not None:
        sys.exit(full_detail(args.full))
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="lv-memory-") as tmp:
        work = Path(tmp)
        env = dict(os.environ, LABEL_VOLUMES_CACHE=str(work / "cache"))
        zarr = write_cells(work / "cells.ome.zarr", (128, 1024, 1024), args.cells)
        atlas = work / "atlas"
        figures = {"convert": peak([CLI, "convert", str(zarr), "-o", str(atlas)], env)}
        manifest = json.loads((atlas / "atlas.json").read_text(encoding="utf-8"))
        structures = len(manifest["structures"])
        size = ["--size", str(args.size), str(args.size)]
        for shading in ("emission", "lit"):
            cmd = [CLI, "render", str(atlas), "-o", str(work / f"{shading}.png"), *size,
                   "--shading", shading]  # fmt: skip
            figures[f"first-render_{shading}"] = peak(cmd, env)  # grids built in it
            figures[f"combined_{shading}"] = peak(cmd, env)
        full = [PY, __file__, "--full", "render", str(atlas), "-o", str(work / "full.png"), *size]
        peak(full, env)  # the full-detail grids built: not measured
        figures["full-detail_emission"] = peak(full, env)
        gap = picture_gap(work / "emission.png", work / "full.png")
        side_by_side(work / "emission.png", work / "full.png", RESULTS / "memory_detail.png")
        objects = [PY, __file__, "--worker", str(atlas), "--size", str(args.size),
                   "--out", str(work / "objects.png")]  # fmt: skip
        figures["objects_emission"] = peak(objects, env)
    gb = {k: v[0] for k, v in figures.items()}
    lines = [
        "# Memory of many structures (benchmarks/memory.py)",
        "",
        f"Load average at the start: {load:.2f} (2 cores). {structures} cell structures "
        f"(OME-Zarr, 128 x 1024 x 1024 voxels), {args.size} px, `final`, whole processes, "
        "peak resident memory (`/usr/bin/time`), grids already built (but in the first "
        "render's).",
        "",
        "| | peak | time |",
        "| --- | --- | --- |",
        *(f"| {k.replace('_', ', ')} | {v[0]:.2f} GB | {v[1]:.1f} s |" for k, v in figures.items()),
        "",
        f"Target: {TARGET_GB} GB. Full detail over detail following the pixels (emission): "
        f"{gb['full-detail_emission'] / gb['combined_emission']:.2f}x; "
        f"objects over combined: {gb['objects_emission'] / gb['combined_emission']:.1f}x.",
        "",
        "Pictures, detail following the pixels against full detail (emission, 0-255): "
        f"RMSE {gap['rmse']:.2f}, 99th percentile {gap['p99']:.1f}, "
        f"over the {gap['pixels']} pixels either shows the cells in. memory_detail.png: the "
        "centre of each (blocks left, full detail right), 3x.",
    ]  # fmt: skip
    data = {"load_average_1min": load, "structures": structures, "peak_gb_seconds": figures,
            "picture_gap": gap}  # fmt: skip
    path = write_report("memory.md", lines, data)
    print("\n".join(lines))
    print(f"written: {path.relative_to(RESULTS.parent.parent)}", file=sys.stderr)


if __name__ == "__main__":
    main()

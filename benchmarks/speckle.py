"""Speckle and speed of the human atlas's renders, before and after the fixes of issue 17.

    .venv/bin/python benchmarks/speckle.py [--repeat N]

Measured side by side in one run, on the seed atlas from ``--view superior``:

- surfaces (item 4): every structure as a translucent surface (0.3), 400 px, 16 samples,
  with the meshes as written (neighbours' coincident faces) and moved in by
  ``surfaces.INSET_VOXELS`` (what renders now); speckle beyond 20/255;
- volumes (item 5): opacity 0.25 per 1 mm, 300 px, the final preset and 8 samples, as one
  volume object per structure and as the combined volume (what renders now); speckle beyond
  40/255 and the render time (median of ``--repeat``), the grids' build time apart;
- the demo (``make demo``'s picture): the silhouette's centre offset and how much of the
  frame's shorter side it fills.

Speckle: the share of silhouette pixels (wholly inside it) that differ from the median of
their 3x3 neighbourhood (tests/speckle.py). Writes benchmarks/results/speckle.md.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import RESULTS, ROOT, SEED_COLORS, SEED_SOURCE, missing, repeat_args, write_report
from speckle import silhouette, speckle

WORK = Path(tempfile.mkdtemp(prefix="lv-speckle-"))
os.environ.setdefault("LABEL_VOLUMES_CACHE", str(WORK / "cache"))


def _levels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64)


def _scene(values: dict):
    """A fresh Blender scene built as ``render`` builds the seed job of ``values``."""
    import bpy

    from label_volumes.addon.plan.values import job_from_values
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene.build import job_camera, place_camera

    base = {"source": str(SEED_SOURCE), "colors": str(SEED_COLORS), "view": "superior",
            "output": str(WORK / "x.png")}  # fmt: skip
    job = job_from_values({**base, **values}, WORK, "benchmark")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.data.scenes[0]
    atlas = build_scene(job, scene, {})
    place_camera(scene, atlas, job_camera(atlas, job))
    return scene, atlas


def _render(scene, name: str) -> tuple[np.ndarray, float]:
    from label_volumes.addon.render.still import render_still

    start = time.perf_counter()
    path = render_still(scene, WORK / f"{name}.png")
    return _levels(path), time.perf_counter() - start


def surfaces_figures() -> dict:
    """Item 4: translucent surfaces with coincident faces and with the inset."""
    from label_volumes.addon.scene import surfaces

    values = {"size": [400, 400], "samples": 16, "look": "surface", "surface_opacity": 0.3,
              "unit_distance": 1.0}  # fmt: skip
    out = {}
    inset = surfaces.INSET_VOXELS
    for name, voxels in (("coincident", 0.0), ("inset", inset)):
        surfaces.INSET_VOXELS = voxels
        try:
            scene, _ = _scene(values)
            px, seconds = _render(scene, f"surfaces_{name}")
        finally:
            surfaces.INSET_VOXELS = inset
        out[name] = {"speckle_pct": 100 * speckle(px, 20), "seconds": seconds}
    return out


def volumes_figures(repeat: int) -> dict:
    """Item 5: one volume object per structure against the combined volume."""
    from label_volumes.addon.scene.combined import volume as combined

    out: dict = {}
    for samples in (None, 8):
        values = {"size": [300, 300], "opacity": 0.25, "unit_distance": 1.0}
        if samples:
            values["samples"] = samples
        start = time.perf_counter()
        scene, atlas = _scene(values)
        build = time.perf_counter() - start
        row = {"scene_build_s": build}
        for path in ("combined", "objects"):
            if path == "objects":
                combined.use_objects(atlas.root)
            times = []
            for n in range(repeat):
                px, seconds = _render(scene, f"volumes_{path}_{samples}_{n}")
                times.append(seconds)
            row[path] = {"speckle_pct": 100 * speckle(px, 40), "render_s": statistics.median(times),
                         "silhouette_px": int(silhouette(px).sum())}  # fmt: skip
        row["speedup"] = row["objects"]["render_s"] / row["combined"]["render_s"]
        out[f"{samples or 1} spp"] = row
    return out


def demo_figures() -> dict:
    """``make demo``'s render: the silhouette's centre offset and its fill."""
    cli = Path(sys.executable).parent / "label-volumes"
    out = WORK / "demo.png"
    subprocess.run([str(cli), "render", str(ROOT / "data" / "sample_labels.mha"), "--colors",
                    str(ROOT / "data" / "sample_colors.txt"), "-o", str(out), "--size", "512",
                    "512", "--clip-plane", "-12.8", "2.8", "48.8", "0", "1", "0"],
                   check=True, capture_output=True)  # fmt: skip
    mask = silhouette(_levels(out))
    rows, cols = np.nonzero(mask)
    h, w = mask.shape
    centre = ((cols.min() + cols.max()) / 2 / w - 0.5, (rows.min() + rows.max()) / 2 / h - 0.5)
    fill = max(cols.max() - cols.min() + 1, rows.max() - rows.min() + 1) / min(h, w)
    return {"centre_offset_pct": [100 * c for c in centre], "fill_pct": 100 * fill}


def main() -> None:
    args = repeat_args(__doc__, default=3)
    if missing(SEED_SOURCE):
        return
    load = os.getloadavg()[0]
    data = {"load_average_1min": load, "surfaces": surfaces_figures(),
            "volumes": volumes_figures(args.repeat), "demo": demo_figures()}  # fmt: skip
    s, v, d = data["surfaces"], data["volumes"], data["demo"]
    lines = [
        "# Speckle and speed (benchmarks/speckle.py)",
        "",
        f"Load average at the start: {load:.2f} (2 cores).",
        "",
        "| scene | before | now |",
        "| --- | --- | --- |",
        f"| surfaces 0.3, 400 px, 16 spp: speckle beyond 20/255 | "
        f"{s['coincident']['speckle_pct']:.2f} % (coincident faces) | "
        f"{s['inset']['speckle_pct']:.2f} % (inset) |",
    ]
    for key, row in v.items():
        lines.append(
            f"| volumes 300 px, {key}: speckle beyond 40/255; render time | "
            f"{row['objects']['speckle_pct']:.4f} %; {row['objects']['render_s']:.2f} s "
            f"(volume objects) | {row['combined']['speckle_pct']:.4f} %; "
            f"{row['combined']['render_s']:.2f} s (combined, {row['speedup']:.2f}x) |"
        )
    lines.append(
        f"| demo picture: centre offset (x, y); fill of the shorter side | | "
        f"{d['centre_offset_pct'][0]:+.1f} %, {d['centre_offset_pct'][1]:+.1f} %; "
        f"{d['fill_pct']:.0f} % |"
    )
    path = write_report("speckle.md", lines, data)
    print("\n".join(lines))
    print(f"written: {path.relative_to(RESULTS.parent.parent)}")


if __name__ == "__main__":
    main()

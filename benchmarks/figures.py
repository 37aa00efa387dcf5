"""The README's pictures of the sample: the demo render, a render made through the panel, and
a publication figure (scale bar, legend beside, axes, labels, cells as points, its SVG).

    .venv/bin/python benchmarks/figures.py

``panel_result.png`` is made the way a Blender user works: the add-on's operators and the
panel's properties (import, per-structure opacity and "not clipped", a clip plane, the left
view, render), run headless because the bpy wheel has no window to screenshot.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SAMPLE = ROOT / "data" / "sample_labels.mha"
COLORS = ROOT / "data" / "sample_colors.txt"


def demo_picture() -> Path:
    """What `make demo` renders, at the same settings."""
    out = RESULTS / "sample_demo.png"
    cli = Path(sys.executable).parent / "label-volumes"
    subprocess.run([str(cli), "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
                    "--size", "512", "512", "--clip-plane", "-12.8", "2.8", "48.8", "0", "1", "0"],
                   check=True)  # fmt: skip
    return out


def panel_picture() -> Path:
    """The sample edited through the add-on's operators and properties, then rendered."""
    import bpy

    import label_volumes

    os.environ.setdefault("LABEL_VOLUMES_CACHE", tempfile.mkdtemp(prefix="lv-figures-"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    label_volumes.register()
    try:
        ops = bpy.ops.label_volumes
        ops.import_label_field(filepath=str(SAMPLE), color_table=str(COLORS))
        scene = bpy.context.scene
        root = scene.label_volumes.atlas
        settings = root.label_volumes
        settings.unit_distance = 1.0  # opacities per mm (the sample's own unit: its voxel)
        for item in settings.structures:
            if "cortex" in item.name:
                item.opacity = 0.04
            if "ventricle" in item.name or "nucleus" in item.name:
                item.opacity = 0.6
                item.clipped = False
        ops.add_clip_plane(normal=(0.0, 1.0, 0.0))
        ops.frame_atlas()
        scene.label_volumes.render_preset = "final"
        scene.label_volumes.render_size = (512, 512)
        out = RESULTS / "panel_result.png"
        ops.render_still(filepath=str(out))
        return out
    finally:
        label_volumes.unregister()


#: The figure's command after SOURCE (its cells file is written beside the figure first).
FIGURE_OPTIONS = [
    "--size", "640", "480", "--structure", "*_cerebral_cortex=0.02", "--structure",
    "*white*=0.03", "--point-radius", "0.6", "--scale-bar", "--legend", "--legend-corner",
    "beside", "--axes", "--annotate", "cerebellum,brainstem,left_caudate_nucleus,"
    "right_lateral_ventricle", "--svg",
]  # fmt: skip


def figure_picture() -> Path:
    """The sample as a figure: 300 cells in two groups (points), every overlay; and its SVG."""
    import numpy as np

    out = RESULTS / "sample_figure.png"
    cells = RESULTS / "sample_figure_cells.csv"
    rng = np.random.default_rng(1)
    rows = ["x,y,z,group"]
    for group, centre in (("labelled cells", (-20, 0, 60)), ("injection site", (0, 5, 45))):
        rows += [f"{x:.2f},{y:.2f},{z:.2f},{group}"
                 for x, y, z in rng.normal(centre, (5, 5, 4), (150, 3))]  # fmt: skip
    cells.write_text("\n".join(rows) + "\n")
    cli = Path(sys.executable).parent / "label-volumes"
    cmd = [str(cli), "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
           "--points", str(cells), *FIGURE_OPTIONS]  # fmt: skip
    subprocess.run(cmd, check=True)
    return out


def main() -> int:
    RESULTS.mkdir(parents=True, exist_ok=True)
    for path in (demo_picture(), panel_picture(), figure_picture()):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The panel's Figure settings: overlays on the panel's render, the legend as the panel shows
the structures (a hidden one left out, an edited colour exactly), and a refusal in one line."""

from __future__ import annotations

import pytest

import helpers
from helpers import read_png, structure_items

addon = helpers.addon
loaded = helpers.loaded

pytestmark = pytest.mark.render


def test_the_panel_s_legend_follows_the_panel(loaded, tmp_path):
    import bpy

    from label_volumes.addon.image.legend import Entry, legend_shapes
    from label_volumes.addon.image.raster import measure_text
    from label_volumes.addon.image.shapes import Rect

    scene = bpy.context.scene
    s = scene.label_volumes
    s.render_size, s.render_preset, s.background = (128, 128), "draft", (0.0, 0.0, 0.0)
    items = structure_items(loaded)
    items[2].visible = False
    items[3].color = (0.2, 0.4, 0.6)  # 51, 102, 153: exactly representable
    s.figure.legend = True
    s.figure.svg = True
    out = tmp_path / "panel.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(out)) == {"FINISHED"}
    image = read_png(out)[..., :3].astype(int)
    names = {int(i.label): i.name for i in loaded.label_volumes.structures if not i.is_group}
    shown = [label for label in sorted(names) if label != 2]
    entries = [Entry(names[v], (51, 102, 153) if v == 3 else (0, 0, 0)) for v in shown]
    swatches = [r for r in legend_shapes(entries, (128, 128), "top-right", (255, 255, 255),
                                         measure_text) if isinstance(r, Rect)]  # fmt: skip
    assert len(swatches) == len(names) - 1  # the hidden structure has no entry
    second = swatches[0]  # label 2 hidden: label 3 comes first
    inner = image[int(second.y) + 1 : int(second.y + second.h) - 1,
                  int(second.x) + 1 : int(second.x + second.w) - 1]  # fmt: skip
    assert inner.size and (inner == (51, 102, 153)).all()
    assert out.with_suffix(".svg").is_file()
    assert names[2] not in out.with_suffix(".svg").read_text()


def test_overlays_on_a_jpeg_are_refused_in_one_line(loaded, tmp_path):
    import bpy

    bpy.context.scene.label_volumes.figure.scale_bar = True
    dest = tmp_path / "x.jpg"
    with pytest.raises(RuntimeError, match=r"--scale-bar is drawn into PNG images; x\.jpg is "
                       r"not one"):  # fmt: skip
        bpy.ops.label_volumes.render_still(filepath=str(dest))
    assert not dest.exists()

"""The sample atlas rendered through its combined volume: every edit of a structure's look shows
on the next render (the grids are rebuilt from a key of the look), in a job's scene as through
the panel; the render says which path it takes; saved scenes and removed atlases leave no
combined volume behind. Renders are 64 px, ``final`` (1 spp, denoised).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.scene.combined import volume as combined
from label_volumes.addon.scene.look import set_structure_look

import helpers
from helpers import COLORS, SAMPLE, read_rgb_levels

addon = helpers.addon  # the fixtures, shared
loaded = helpers.loaded

pytestmark = pytest.mark.render

#: Mean |combined - objects| per pixel of the silhouette, and the largest, in 8-bit levels:
#: the two paths march the same emission and absorption (measured: 0.3-1.0 and 3-8; the
#: objects' render has a few dots along overlapping structures' seams that the combined
#: volume has not, see test_combined_speckle.py).
MEAN_GAP, MAX_GAP = 1.5, 12.0
#: Mean change per silhouette pixel an edit must make at least (measured 8-96 levels).
CHANGED = 5.0


def sample_job(tmp_path: Path, **kw):
    from label_volumes.addon.plan.jobs import RenderJob

    kw.setdefault("size", (64, 64))
    return RenderJob(source=Path(SAMPLE), colors=Path(COLORS), output=tmp_path / "out.png",
                     preset="final", **kw)  # fmt: skip


class Renders:
    """Renders of one scene to numbered PNGs, as 8-bit levels."""

    def __init__(self, scene, tmp_path: Path) -> None:
        self.scene, self.tmp, self.n = scene, tmp_path, 0

    def __call__(self) -> np.ndarray:
        from label_volumes.addon.render.still import render_still

        self.n += 1
        return read_rgb_levels(render_still(self.scene, self.tmp / f"r{self.n}.png"))


def gaps(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and largest |a - b| (mean over channels) over the pixels either silhouette has."""
    shown = (a.min(-1) < 250) | (b.min(-1) < 250)
    d = np.abs(a - b).mean(-1)[shown]
    return float(d.mean()), float(d.max())


def test_every_edit_shows_on_the_next_render(blender, tmp_path, monkeypatch):
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene import clip
    from label_volumes.addon.scene.build import place_camera

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    job = sample_job(tmp_path)
    scene = blender.data.scenes[0]
    atlas = build_scene(job, scene, {})
    place_camera(scene, atlas, None)
    render = Renders(scene, tmp_path)
    s = atlas.structures
    lines: list[str] = []

    def both() -> np.ndarray:
        lines.clear()
        combined.prepare_volumes(scene, lines.append)  # as every render of the command line
        ours = render()
        combined.use_objects(atlas.root)
        mean, largest = gaps(ours, render())
        assert mean <= MEAN_GAP and largest <= MAX_GAP, (mean, largest)
        return ours

    before = both()
    edits = [
        ("opacity", lambda: set_structure_look(s[2], alpha=0.02), True),
        ("colour", lambda: set_structure_look(s[3], color_srgb=(0.0, 1.0, 0.0)), True),
        (
            "unit distance",
            lambda: [set_structure_look(o, unit_distance_mm=4.0) for o in s.values()],
            True,
        ),
        (
            "a clip plane",
            lambda: clip.add_clip_plane(atlas.root, (-12.0, 0.0, 55.0), (1.0, 0.0, 0.0)),
            False,
        ),
        ("exempt from clipping", lambda: set_structure_look(s[3], clipped=False), True),
        ("visibility", lambda: set_structure_look(s[3], visible=False), True),
    ]
    for what, edit, rebuilds in edits:
        edit()
        after = both()
        shown = (after.min(-1) < 250) | (before.min(-1) < 250)
        change = float(np.abs(after - before).mean(-1)[shown].mean())
        assert change >= CHANGED, f"{what}: the render changed by {change:.1f} levels only"
        built = any("grids built" in line for line in lines)
        assert built == rebuilds, (what, lines)
        before = after


def test_a_panel_edit_shows_on_the_next_render(loaded, tmp_path):
    import bpy

    from label_volumes.addon.render.still import render_still

    from helpers import structure_items

    root = loaded
    scene = bpy.context.scene
    scene.label_volumes.render_size = (64, 64)
    first, second, objects = (tmp_path / f"{n}.png" for n in ("first", "second", "objects"))
    combined_files = Path(os.environ["LABEL_VOLUMES_CACHE"]) / "combined"
    assert bpy.ops.label_volumes.render_still(filepath=str(first)) == {"FINISHED"}
    assert len(list(combined_files.glob("*.vdb"))) == 1  # rendered through a combined volume
    assert combined.combined_object(root) is None  # and none left behind in the scene
    assert not any(o.get("lv_in_combined") is not None for o in bpy.data.objects)
    for item in structure_items(root).values():
        if item.object is not None and int(item.object["lv_label"]) in (2, 3):
            item.opacity = 0.02  # the cortex, through the panel's property
    assert bpy.ops.label_volumes.render_still(filepath=str(second)) == {"FINISHED"}
    assert len(list(combined_files.glob("*.vdb"))) == 2  # the new look's grids
    a, b = read_rgb_levels(first), read_rgb_levels(second)
    shown = (a.min(-1) < 250) | (b.min(-1) < 250)
    assert np.abs(a - b).mean(-1)[shown].mean() >= CHANGED
    render_still(scene, objects)  # Blender's own render: the structures' objects, same look
    mean, largest = gaps(b, read_rgb_levels(objects))
    assert mean <= MEAN_GAP and largest <= MAX_GAP


def test_the_render_says_which_path_it_takes(blender, tmp_path, monkeypatch):
    from label_volumes.addon.render.frame_loop import render_jobs

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    lines: list[str] = []
    render_jobs([sample_job(tmp_path, size=(32, 32))], say=lines.append)
    said = [line for line in lines if line.startswith("volumes:")]
    assert len(said) == 1 and said[0].startswith(
        "volumes: one combined volume of 12 structures (grids built in "
    ), lines
    lines.clear()
    render_jobs([sample_job(tmp_path, size=(32, 32), edge=0.5)], say=lines.append)
    assert "volumes: 12 volume objects (edge emphasis needs each structure's own shader)" in lines


def test_saved_scenes_and_removed_atlases_keep_no_combined_volume(blender, tmp_path, monkeypatch):
    from label_volumes.addon.render.frame_loop import render_jobs
    from label_volumes.addon.scene import atlas as atlas_mod
    from label_volumes.addon.scene.objects import ATLAS_PROP, structure_objects

    bpy = blender
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    saved = tmp_path / "scene.blend"
    render_jobs([sample_job(tmp_path, size=(32, 32), save_blend=saved)])
    assert len(list((tmp_path / "cache" / "combined").glob("*.vdb"))) == 1
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    root = next(o for o in bpy.data.objects if ATLAS_PROP in o and o.type == "EMPTY")
    assert combined.combined_object(root) is None  # F12 renders the structures themselves
    assert not [o for o in bpy.data.objects if o.get("lv_combined")]
    structures = structure_objects(root)
    assert all(o.visible_camera and "lv_in_combined" not in o for o in structures.values())

    combined.choose_volumes(root)
    assert combined.combined_object(root) is not None
    assert atlas_mod.remove_atlas(root) == 12
    assert not [o for o in bpy.data.objects if o.get("lv_combined")]
    assert not [v for v in bpy.data.volumes if "combined" in v.name]

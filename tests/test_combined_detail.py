"""The combined volume's detail follows the render's pixels (addon/scene/combined/detail.py):
blocks of 2 voxels along an axis where they span at most two thirds of a pixel at the atlas's
nearest depth, the atlas's own voxels where the camera is close; the picture stays the
picture. Renders of the sample, 24 px.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_combined_edits import gaps
from test_combined_edits import sample_job as edits_job

from label_volumes.addon.scene.combined import detail
from label_volumes.addon.scene.combined import volume as combined
from label_volumes.addon.scene.objects import world_matrix

from helpers import read_rgb_levels

pytestmark = pytest.mark.render

#: Mean and largest |blocks - own voxels| per silhouette pixel, 8-bit levels (measured at
#: 24 px, orthographic, blocks of 2 x 2 x 1: 1.47 and 16.3, over 290 pixels).
MEAN_GAP, MAX_GAP = 2.0, 24.0
#: How much farther than the atlas's own voxels the blocks may be from the picture rendered
#: at 4x the pixels and averaged down (measured: 2.03 against 2.01 levels; with blocks up to
#: a whole pixel, a rule tried before, 2 x 2 x 2 here: 2.74, and a gap of 2.64 above).
TRUTH_RATIO = 1.1


def sample_job(tmp_path: Path, **kw):
    """The sample's job (:func:`test_combined_edits.sample_job`) at 24 px, orthographic."""
    kw.setdefault("size", (24, 24))
    kw.setdefault("orthographic", True)  # 3.5 mm a pixel: blocks of 2 x 2 x 1
    return edits_job(tmp_path, **kw)


@pytest.fixture
def sample_scene(blender, tmp_path, monkeypatch):
    """The sample's scene as the command line builds it, its camera placed, 20 x 20 px."""
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene.build import place_camera

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    scene = blender.data.scenes[0]
    job = sample_job(tmp_path, size=(20, 20), orthographic=False)
    atlas = build_scene(job, scene, {}, volumes=False)
    place_camera(scene, atlas, None)
    return scene, atlas


def mm(root) -> float:
    """World units per atlas mm (the root's scale)."""
    return float(np.linalg.norm(np.array(world_matrix(root))[:3, 0]))


def test_pixel_footprint_is_blenders_camera(sample_scene):
    scene, _ = sample_scene
    cam = scene.camera
    cam.data.type = "PERSP"
    cam.data.sensor_fit = "AUTO"
    cam.data.sensor_width, cam.data.lens = 36.0, 50.0
    cam.data.shift_x = cam.data.shift_y = 0.0
    scene.render.resolution_percentage = 100
    # a 36 mm sensor behind a 50 mm lens spans 2 x 0.36 x depth across its 20 pixels
    assert detail.pixel_footprint(scene, cam, 100.0) == pytest.approx(2 * 0.36 * 100 / 20)
    scene.render.resolution_percentage = 50  # 10 pixels
    assert detail.pixel_footprint(scene, cam, 100.0) == pytest.approx(2 * 0.36 * 100 / 10)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 7.0
    assert detail.pixel_footprint(scene, cam, 1e6) == pytest.approx(7.0 / 10)
    cam.data.type = "PANO"
    assert detail.pixel_footprint(scene, cam, 100.0) is None


def test_blocks_fit_in_a_pixel_on_each_axis(sample_scene):
    scene, atlas = sample_scene
    cam = scene.camera
    scale = mm(atlas.root)
    cam.data.type = "ORTHO"
    scene.render.resolution_percentage = 100
    # the sample's voxels: 0.8 x 0.8 x 1.2 mm; blocks of 2 span 1.6 x 1.6 x 2.4 mm, within
    # two thirds of a pixel where a pixel spans 2.4 x 2.4 x 3.6 mm
    for mm_per_pixel, blocks in ((2.3, (1, 1, 1)), (2.5, (2, 2, 1)), (3.7, (2, 2, 2))):
        cam.data.ortho_scale = 20 * mm_per_pixel * scale
        assert detail.detail_factor(scene, atlas.root) == blocks, mm_per_pixel
    cam.data.ortho_scale = 20 * 1e4 * scale  # a dot: the coarsest blocks, no more
    m = detail.MAX_FACTOR
    assert m == 2 and detail.detail_factor(scene, atlas.root) == (m, m, m)


def test_near_inside_and_missing_cameras_keep_the_atlas_voxels(sample_scene):
    import mathutils

    scene, atlas = sample_scene
    cam = scene.camera
    cam.data.type = "PERSP"
    placed = np.array(world_matrix(cam))
    scene.render.resolution_percentage = 50
    assert max(detail.detail_factor(scene, atlas.root)) > 1  # 10 px for a 96-voxel field
    inside = placed.copy()
    inside[:3, 3] = np.array(world_matrix(atlas.root))[:3, 3]  # at the field's corner
    cam.matrix_basis = mathutils.Matrix(inside.tolist())
    assert detail.detail_factor(scene, atlas.root) == detail.FULL
    cam.matrix_basis = mathutils.Matrix(placed.tolist())
    cam.data.type = "PANO"
    assert detail.detail_factor(scene, atlas.root) == detail.FULL
    scene.camera = None
    assert detail.detail_factor(scene, atlas.root) == detail.FULL


def test_small_renders_use_blocks_and_show_the_same_picture(blender, tmp_path, monkeypatch):
    from label_volumes.addon.render.frame_loop import render_jobs

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    lines: list[str] = []
    coarse = render_jobs([sample_job(tmp_path / "a")], say=lines.append)[0]
    said = [line for line in lines if line.startswith("volumes:")]
    assert len(said) == 1 and " in blocks of " in said[0], lines
    blocks = tuple(
        int(n) for n in said[0].split(" in blocks of ")[1].split(" voxels")[0].split(" x ")
    )
    assert blocks == (2, 2, 1)
    files = sorted((tmp_path / "cache" / "combined").glob("*.vdb"))
    assert len(files) == 1 and files[0].stem.endswith("-" + "x".join(map(str, blocks)))

    monkeypatch.setattr(combined, "detail_factor", lambda scene, root: detail.FULL)
    lines.clear()
    full = render_jobs([sample_job(tmp_path / "b")], say=lines.append)[0]
    assert not any(" in blocks of " in line for line in lines)
    a, b = read_rgb_levels(coarse), read_rgb_levels(full)
    shown = (a.min(-1) < 250) | (b.min(-1) < 250)
    assert shown.sum() > 100
    mean, largest = gaps(a, b)
    assert mean <= MEAN_GAP and largest <= MAX_GAP, (mean, largest)
    # the picture at 4x the pixels, averaged down: the blocks are no farther from it
    fine = read_rgb_levels(render_jobs([sample_job(tmp_path / "c", size=(96, 96))])[0])
    truth = fine.reshape(24, 4, 24, 4, 3).mean(axis=(1, 3))
    to_truth = [float(np.abs(x - truth).mean(-1)[shown].mean()) for x in (a, b)]
    assert to_truth[0] <= to_truth[1] * TRUTH_RATIO, to_truth
    # fewer voxels held: the coarse grids' file is the smaller
    both = sorted((tmp_path / "cache" / "combined").glob("*.vdb"), key=lambda p: p.stat().st_size)
    assert both[0] == files[0] and both[0].stat().st_size < both[1].stat().st_size / 2

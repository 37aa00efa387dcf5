"""Speckle in volume renders of the human atlas from above (issue 17, item 5).

The seed atlas (149 structures) from ``--view superior`` at 300 px, opacity 0.25 per 1 mm, the
final preset, on white: rendered as one volume object per structure, thin cortex over white
matter shows dots (the left postcentral region, the midline) that more samples do not remove;
rendered as the one combined volume that ``render`` now uses (addon/scene/combined), it has
none. Speckle is the share of silhouette pixels (wholly inside it) that differ from their 3x3
median by more than 40/255 (tests/speckle.py). The combined render also stays the seed's
picture: its silhouette is the objects' one, and colours agree on average.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from speckle import silhouette, speckle, speckle_mask

from helpers import read_rgb_levels

pytestmark = [pytest.mark.seed, pytest.mark.render]

SIZE = 300
#: Speckle of the combined volume's render at most: the issue's bar. Measured (Blender 5.0,
#: 1 spp): 0.000 % at 1 mm (objects: 0.0125 %, one 2 x 2 px dot), 0.0125 % at the atlas's own
#: unit distance (0.5 mm, twice as dense; objects: 0.037 %).
COMBINED_MAX = 0.0002
#: Silhouette IoU and mean colour gap (8-bit levels) between the two paths, bounds.
IOU_MIN, GAP_MAX = 0.99, 3.0


def _scene(seed_atlas: Path, blender, tmp_path: Path, unit_distance: float | None):
    """The seed atlas from above, built as ``render`` builds it; (scene, atlas)."""
    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene.build import job_camera, place_camera

    job = RenderJob(
        source=seed_atlas / "brain_segmentation.mha", colors=seed_atlas / "colorfile.txt",
        output=tmp_path / "seed.png", size=(SIZE, SIZE), opacity=0.25,
        unit_distance=unit_distance, view="superior",
    )  # fmt: skip
    scene = blender.data.scenes[0]
    atlas = build_scene(job, scene, {})  # prepares the combined volume
    place_camera(scene, atlas, job_camera(atlas, job))
    return scene, atlas


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))


def test_the_combined_volume_has_no_speckle_where_the_objects_have(
    seed_atlas, blender, tmp_path, cache
):
    from label_volumes.addon.render.still import render_still
    from label_volumes.addon.scene.combined import volume as combined

    scene, atlas = _scene(seed_atlas, blender, tmp_path, 1.0)
    assert combined.combined_object(atlas.root) is not None
    one = read_rgb_levels(render_still(scene, tmp_path / "combined.png"))
    combined.use_objects(atlas.root)
    objects = read_rgb_levels(render_still(scene, tmp_path / "objects.png"))

    assert silhouette(one).sum() > 0.3 * SIZE * SIZE
    s_one = speckle(one, 40)
    assert s_one <= COMBINED_MAX, f"combined: {100 * s_one:.4f} % speckle"
    assert speckle_mask(objects, 40).any()  # the dots the measure is for, in the objects' render
    a, b = silhouette(one), silhouette(objects)
    assert (a & b).sum() / (a | b).sum() >= IOU_MIN
    gap = float(np.abs(one - objects).mean(-1)[a & b].mean())
    assert gap <= GAP_MAX, f"mean colour gap {gap:.2f} levels"


def test_at_the_atlas_own_unit_distance_too(seed_atlas, blender, tmp_path, cache):
    """The default unit distance (the voxel edge, 0.5 mm: twice the density) is under the bar."""
    from label_volumes.addon.render.still import render_still

    scene, _ = _scene(seed_atlas, blender, tmp_path, None)
    one = read_rgb_levels(render_still(scene, tmp_path / "combined.png"))
    assert silhouette(one).sum() > 0.3 * SIZE * SIZE
    assert speckle(one, 40) <= COMBINED_MAX, f"{100 * speckle(one, 40):.4f} % speckle"

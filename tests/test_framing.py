"""The default camera frames what the render shows: visible structures, cut by the clips,
centred and filling the frame (atlas.json's coarse ``occupancy`` of each structure)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from label_volumes.addon.plan.vtk_camera import SEED_CAMERA, frame_points, project_vtk
from label_volumes.convert.grids.density import OCCUPANCY_CELLS, occupancy_bits

from helpers import read_png

DIRECTION = np.subtract(SEED_CAMERA.position, SEED_CAMERA.focal_point)


def _bits(hex_text: str) -> np.ndarray:
    n = OCCUPANCY_CELLS
    return np.unpackbits(np.frombuffer(bytes.fromhex(hex_text), np.uint8))[: n**3].reshape(n, n, n)


@pytest.mark.parametrize("aspect", [1.0, 1.6, 0.6])
def test_frame_points_centres_the_projected_points_and_fills_the_tighter_side(aspect):
    rng = np.random.default_rng(3)
    points = rng.normal(size=(400, 3)) * (30.0, 8.0, 12.0) + (100.0, -40.0, 7.0)
    cam = frame_points(points, DIRECTION, SEED_CAMERA.view_up, 30.0, aspect, margin=1.1)
    width, height = round(200 * aspect), 200
    px = project_vtk(points, cam, width, height)
    lo, hi = np.nanmin(px, axis=0), np.nanmax(px, axis=0)
    centre = (lo + hi) / 2 / (width, height) - 0.5
    assert np.all(np.abs(centre) < 0.005), centre  # centred to half a percent
    fill = max((hi - lo) / (width, height))
    assert fill == pytest.approx(1 / 1.1, abs=0.01)  # the tighter side, margin 1.1


def test_occupancy_marks_the_cells_a_structure_fills():
    """An L of voxels on a 16^3 box: the cells of its two arms, not the empty corner."""
    i, j, k = np.meshgrid(np.arange(16), np.arange(16), np.arange(16), indexing="ij")
    inside = (i < 4) | (j < 4)  # an L in i-j, through all of k
    ijk = tuple(a[inside] for a in (i, j, k))
    m = np.diag([0.5, 0.5, 0.5, 1.0])  # 0.5 mm voxels
    m[:3, 3] = (10.0, 20.0, 30.0)
    bbox = [[10.0, 20.0, 30.0], [17.5, 27.5, 37.5]]
    cells = _bits(occupancy_bits(ijk, m, bbox))  # [a, b, c] = cell (i, j, k) as packed: c, b, a
    occupied = cells.transpose(2, 1, 0)  # bit a + n b + n^2 c  ->  [a, b, c]
    assert occupied[:2, :, :].all() and occupied[:, :2, :].all()  # both arms, every k
    assert not occupied[2:, 2:, :].any()  # the empty corner of the L


def test_a_thin_structure_keeps_every_cell_it_touches():
    """A 1-voxel diagonal line through a 40^3 box fills no cell to a quarter, so every cell it
    touches counts (and only those: the diagonal ones)."""
    ijk = (np.arange(40), np.arange(40), np.arange(40))
    m = np.eye(4)
    cells = _bits(occupancy_bits(ijk, m, [[0.0, 0.0, 0.0], [39.0, 39.0, 39.0]]))
    diagonal = np.arange(OCCUPANCY_CELLS)
    assert cells[diagonal, diagonal, diagonal].all() and cells.sum() == OCCUPANCY_CELLS


@pytest.mark.render
def test_the_demo_picture_is_centred_and_fills_the_frame(tmp_path, sample_labels, sample_colors):
    """make demo's scene (the sample, cut by its clip plane): the silhouette's box is centred
    within 5 % and fills at least 70 % of the frame (it sat 7.7 % low, filling 52 %)."""
    atlas, image = tmp_path / "atlas", tmp_path / "demo.png"
    run = [sys.executable, "-m", "label_volumes"]
    convert = [
        *run,
        "convert",
        str(sample_labels),
        "--colors",
        str(sample_colors),
        "-o",
        str(atlas),
    ]
    subprocess.run(convert, check=True, capture_output=True, timeout=300)
    assert all(s["occupancy"] for s in json.loads((atlas / "atlas.json").read_text())["structures"])
    clip = ["--clip-plane", "-12.8", "2.8", "48.8", "0", "1", "0"]
    render = [*run, "render", str(atlas), "-o", str(image), "--size", "96", "96", "--preset",
              "draft", *clip]  # fmt: skip
    subprocess.run(render, check=True, capture_output=True, timeout=300)
    rgb = read_png(image)[..., :3].astype(float)
    ys, xs = np.nonzero(np.abs(rgb - rgb[0, 0]).max(axis=-1) > 8)
    centre = np.array([(xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2]) / 96 - 0.5
    fill = max(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1) / 96
    assert np.all(np.abs(centre) <= 0.05), centre
    assert fill >= 0.70, fill

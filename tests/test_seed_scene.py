"""The seed's scene renders like the seed's reference (``4-gpu-raycast-clipped.png``).

The seed atlas (149 structures), the seed camera, clip plane z <= 255.25, opacity 0.25 per mm,
emission, white background, rendered at 200 x 200 through the library (``render_jobs``) and
compared with the reference box-averaged from 800 to 200 px:

* silhouette: pixels with some channel below 250 (white background) in both images; IoU;
* colour: mean absolute difference per channel (8-bit levels) inside both silhouettes.

Thresholds come from measurements (see ``IOU_MIN`` and ``COLOUR_MAX``). Skipped where
``../shared/seed`` is absent. Takes about 4 s on 2 cores (conversion into a temporary cache
included).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from helpers import SEED_REFERENCE, read_rgb_levels

pytestmark = [pytest.mark.seed, pytest.mark.render]

SIZE = 200
WHITE_THRESHOLD = 250
#: Silhouette IoU. Measured: 0.975 for this test (draft, 1 spp, 200 px; final 0.974), 0.983-0.985
#: for 400 px renders (1-4 spp, step rate 1-4, denoised or not) box-averaged to 200 px, and
#: 0.980-0.986 for white thresholds 240-254 at 400 px. The seed's other clipped
#: VTK 5 renders of the same scene score 0.977-0.985 against this reference, the unclipped
#: one (``1-raycast.png``) 0.72: 0.95 catches a missing clip or a wrong camera, not noise.
IOU_MIN = 0.95
#: Mean |ours - reference| per channel inside both silhouettes, 8-bit levels. Measured 25.6
#: for this test (final 25.3; 24.9-25.0 for 400 px renders box-averaged to 200 px). The
#: difference is systematic: ours is lighter (mean RGB 151/171/160 against 137/146/141 inside
#: the silhouettes at 400 px) and the reference's boundaries are greyer (not investigated:
#: perhaps VTK blending label 0's black into boundary samples, or its opacity correction).
#: For scale: the seed's other clipped VTK 5 mappers differ from this reference by 35-42,
#: a greyscale render of ours by 34, ours with red and blue swapped by 50.
COLOUR_MAX = 30.0


def downsample(rgb: np.ndarray, size: int) -> np.ndarray:
    n = rgb.shape[0] // size
    return rgb[: n * size, : n * size].reshape(size, n, size, n, 3).mean(axis=(1, 3))


def compare(ours: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(silhouette IoU, mean colour difference inside both silhouettes)."""
    m_ours = ours.min(axis=-1) < WHITE_THRESHOLD
    m_ref = ref.min(axis=-1) < WHITE_THRESHOLD
    both = m_ours & m_ref
    iou = float(both.sum() / max(1, (m_ours | m_ref).sum()))
    colour = float(np.abs(ours[both] - ref[both]).mean()) if both.any() else 255.0
    return iou, colour


def seed_job(source: Path, colors: Path, output: Path):
    from label_volumes.addon.plan.jobs import RenderJob

    return RenderJob(
        source=source, output=output, colors=colors, size=(SIZE, SIZE), preset="draft",
        opacity=0.25, unit_distance=1.0, shading="emission", background=(1.0, 1.0, 1.0),
        clip_planes=[(0.25, 0.25, 255.25, 0.0, 0.0, -1.0)],
        camera_position=(-256.0, -256.0, 512.0), camera_focal_point=(0.0, 0.0, 255.0),
        camera_view_up=(0.46, -0.80, -0.38), camera_view_angle=30.0,
    )  # fmt: skip


def test_seed_scene_matches_reference(seed_atlas, blender, tmp_path, monkeypatch):
    from label_volumes.addon.render.frame_loop import render_jobs

    reference = SEED_REFERENCE / "4-gpu-raycast-clipped.png"
    if not reference.is_file():
        pytest.skip(f"{reference} not found")
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "seed.png"
    job = seed_job(seed_atlas / "brain_segmentation.mha", seed_atlas / "colorfile.txt", out)
    assert render_jobs([job]) == [out.resolve()]

    ours = read_rgb_levels(out)
    ref = downsample(read_rgb_levels(reference), SIZE)
    assert ours.shape == ref.shape == (SIZE, SIZE, 3)
    iou, colour = compare(ours, ref)
    assert iou >= IOU_MIN, f"silhouette IoU {iou:.3f} < {IOU_MIN}"
    assert colour <= COLOUR_MAX, f"mean colour difference {colour:.1f} > {COLOUR_MAX}"


def test_display_compositing_comes_closer_to_vtk(seed_atlas, blender, tmp_path, monkeypatch):
    """VTK 5 blended display values: with ``compositing="display"`` our mean colour inside the
    silhouette moves onto the reference's (measured: 132/159/150 against 137/147/141, where
    linear blending gives 151/171/160) and the mean difference drops from 25.6 to 22.8."""
    from label_volumes.addon.render.frame_loop import render_jobs

    reference = SEED_REFERENCE / "4-gpu-raycast-clipped.png"
    if not reference.is_file():
        pytest.skip(f"{reference} not found")
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    ref = downsample(read_rgb_levels(reference), SIZE)
    results = {}
    for mode in ("linear", "display"):
        out = tmp_path / f"{mode}.png"
        job = seed_job(seed_atlas / "brain_segmentation.mha", seed_atlas / "colorfile.txt", out)
        job.compositing = mode
        render_jobs([job])
        ours = read_rgb_levels(out)
        both = (ours.min(-1) < WHITE_THRESHOLD) & (ref.min(-1) < WHITE_THRESHOLD)
        brightness_gap = abs(ours[both].mean() - ref[both].mean())
        results[mode] = (compare(ours, ref)[1], brightness_gap)
    assert results["display"][0] < results["linear"][0] - 1.5
    assert results["display"][1] < 8 < results["linear"][1]

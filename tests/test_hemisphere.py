"""``--hemisphere left|right``: one side of a BrainGlobe atlas by its hemisphere map (an
asymmetric atlas's hemispheres.tiff, kept as hemispheres.vdb) or, for a symmetric one, its
array's midline; the other side is left out of the combined volume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from helpers import COLORS, SAMPLE, read_rgb_levels, run

tifffile = pytest.importorskip("tifffile")

SHAPE = (10, 8, 16)  # asr: anterior->posterior, superior->inferior, right->left
RES_UM = 100.0
SPLIT = 5  # the map's own split along r: not the midline (7.5)


def _atlas(folder: Path, symmetric: bool) -> Path:
    """A classic BrainGlobe atlas: one structure across both sides, one on the right only;
    with a hemisphere map split at r = SPLIT unless ``symmetric``."""
    folder.mkdir(parents=True)
    a = np.zeros(SHAPE, np.uint32)
    a[2:8, 2:6, 1:15] = 385
    a[3:6, 3:5, 1:4] = 985  # r small: the right side
    meta = {"name": "hemi", "citation": "", "atlas_link": "", "species": "Mus musculus",
            "symmetric": symmetric, "resolution": [RES_UM] * 3, "orientation": "asr",
            "shape": list(SHAPE), "version": "1.0", "additional_references": []}  # fmt: skip
    (folder / "metadata.json").write_text(json.dumps(meta))
    rows = [(997, "root", "root", [255, 255, 255], [997]),
            (385, "VISp", "Primary visual area", [8, 133, 140], [997, 385]),
            (985, "MOp", "Primary motor area", [200, 60, 40], [997, 985])]  # fmt: skip
    (folder / "structures.json").write_text(json.dumps(
        [{"id": i, "acronym": c, "name": n, "rgb_triplet": rgb, "structure_id_path": p}
         for i, c, n, rgb, p in rows]))  # fmt: skip
    tifffile.imwrite(folder / "annotation.tiff", a, photometric="minisblack")
    if not symmetric:
        hem = np.where(np.arange(SHAPE[2]) >= SPLIT, 1, 2).astype(np.uint8)  # r large: left
        tifffile.imwrite(folder / "hemispheres.tiff", np.broadcast_to(hem, SHAPE).copy(),
                         photometric="minisblack")  # fmt: skip
    return folder


def _world_x(r: np.ndarray) -> np.ndarray:
    """RAS x (mm) of index r of the asr array (the left-posterior-inferior corner at 0)."""
    return (SHAPE[2] - 1 - r) * RES_UM / 1000


def test_the_map_is_kept_voxel_for_voxel(tmp_path):
    from label_volumes.convert.grids.hemispheres import HEMISPHERE_FILE
    from label_volumes.convert.manifest import read_manifest
    from label_volumes.convert.pipeline import convert
    from label_volumes.convert.vdb import openvdb

    out = tmp_path / "out"
    convert(_atlas(tmp_path / "hemi", symmetric=False), out)
    manifest = read_manifest(out)
    assert manifest.hemispheres == HEMISPHERE_FILE
    grid = openvdb().read(str(out / HEMISPHERE_FILE), "hemisphere")
    dense = np.zeros(manifest.dims, np.float32)
    grid.copyToArray(dense, ijk=(0, 0, 0))
    m = np.asarray(manifest.index_to_world)
    index = np.stack(np.meshgrid(*(np.arange(n) for n in manifest.dims), indexing="ij"), -1)
    x = index.reshape(-1, 3) @ m[0, :3] + m[0, 3]
    expected = np.where(x <= _world_x(np.array(SPLIT)) + 1e-9, 1.0, 2.0)  # left: x small
    assert np.array_equal(dense.reshape(-1), expected)
    symmetric = tmp_path / "sym"
    convert(_atlas(tmp_path / "hemi_sym", symmetric=True), symmetric)
    assert read_manifest(symmetric).hemispheres == "symmetric"
    assert not (symmetric / HEMISPHERE_FILE).exists()


def _columns(png: Path) -> np.ndarray:
    """Which image columns show the atlas."""
    return (np.abs(read_rgb_levels(png) - 255).max(-1) > 12).any(axis=0)


@pytest.mark.render
@pytest.mark.parametrize("symmetric", [False, True])
def test_one_side_renders_by_the_map(tmp_path, capsys, monkeypatch, symmetric):
    """From above (anterior up) the left side is on the image's left; left and right share
    no column, together they are the whole atlas; the map's split is not the midline."""
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    folder = _atlas(tmp_path / "hemi", symmetric)
    common = ["--size", "96", "96", "--preset", "draft", "--view", "superior",
              "--opacity", "0.9", "--unit-distance", "0.1"]  # fmt: skip
    seen = {}
    for side in ("both", "left", "right"):
        png = tmp_path / f"{side}.png"
        extra = [] if side == "both" else ["--hemisphere", side]
        code, _, err = run(capsys, "render", str(folder), "-o", str(png), *common, *extra)
        assert code == 0, err
        seen[side] = _columns(png)
    left, right, both = (np.flatnonzero(seen[k]) for k in ("left", "right", "both"))
    assert left.size and right.size
    voxel = both.size / 14  # image columns per voxel: the wide structure spans 14 along r
    assert left.max() - right.min() < 1.5 * voxel  # they meet, smoothed across one voxel
    assert left.min() <= both.min() + 1 and right.max() >= both.max() - 1
    fraction = (left.max() + 1 - both.min()) / (both.max() + 1 - both.min())
    # the map splits at x = 1.0 mm of 0.1..1.4: the left (small x, on the image's left seen
    # from above) is 9/13 of the width; the midline splits it in half
    print(f"left side: {fraction:.2f} of the width")
    if symmetric:
        assert abs(fraction - 0.5) < 0.1
    else:
        assert abs(fraction - 9 / 13) < 0.1


def test_an_atlas_without_a_map_is_refused_before_rendering(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    atlas = tmp_path / "atlas"
    assert run(capsys, "convert", str(SAMPLE), "--colors", str(COLORS), "-o", str(atlas))[0] == 0
    out = tmp_path / "x.png"
    code, stdout, err = run(capsys, "render", str(atlas), "-o", str(out), "--hemisphere", "left")
    assert code == 2 and stdout == ""
    assert err.strip() == (
        "label-volumes: error: --hemisphere: atlas has no hemisphere map and is not known to "
        "be symmetric (BrainGlobe atlases tell both): cut it with --clip-plane instead"
    )
    assert not out.exists()


def test_an_asymmetric_atlas_without_a_map_is_told_so(tmp_path, capsys, monkeypatch):
    """A BrainGlobe atlas saying it is not symmetric yet shipping no hemispheres.tiff: no map
    to cut by, whenever it was converted (not "converted before hemisphere maps were kept")."""
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    source = _atlas(tmp_path / "hemi", symmetric=False)
    (source / "hemispheres.tiff").unlink()
    out = tmp_path / "x.png"
    for atlas in (source, tmp_path / "atlas"):  # converted in the render, then beforehand
        if atlas != source:
            assert run(capsys, "convert", str(source), "-o", str(atlas))[0] == 0
        argv = ["render", str(atlas), "-o", str(out), "--hemisphere", "left"]
        code, stdout, err = run(capsys, *argv)
        assert code == 2 and stdout == ""
        assert err.strip().splitlines()[-1] == (
            f"label-volumes: error: --hemisphere: {atlas.name} has no hemisphere map and is not "
            "known to be symmetric (BrainGlobe atlases tell both): cut it with --clip-plane "
            "instead"
        )
        assert not out.exists()

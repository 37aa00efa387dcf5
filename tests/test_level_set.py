"""``convert --level-set``: a narrow-band signed distance grid per structure beside its density.

Every value is read back from the written files with OpenVDB alone, as Houdini would read them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from label_volumes import api
from label_volumes.convert.export import export_atlas
from label_volumes.convert.grids.density import LabelVoxels, density_block
from label_volumes.convert.manifest import GRID_NAME, LEVEL_SET_NAME
from label_volumes.convert.vdb import openvdb

from helpers import SAMPLE_COLORS, SAMPLE_LABELS, read_grids, read_png, run

#: Voxel sizes (mm) along i, j, k: anisotropic, so distances must be measured in mm per axis.
SPACING = (0.5, 0.5, 1.0)
ORIGIN = (-3.0, 2.0, 10.0)
LINE = 1  # a 1-voxel-thick line along i
CUBE = 2  # a 6-voxel cube: it has a deep interior
LINE_J, LINE_K = 15, 14  # clear of the cube
CUBE_LO, CUBE_HI = (4, 4, 4), (10, 10, 10)  # voxels [lo, hi) on each axis


def write_field(folder: Path) -> Path:
    """The line and the cube as a MetaImage written by SimpleITK (an independent writer)."""
    import SimpleITK as sitk

    a = np.zeros((32, 20, 20), np.uint8)  # i, j, k
    a[4:28, LINE_J, LINE_K] = LINE
    a[CUBE_LO[0] + 16 : CUBE_HI[0] + 16, CUBE_LO[1] : CUBE_HI[1], CUBE_LO[2] : CUBE_HI[2]] = CUBE
    img = sitk.GetImageFromArray(np.ascontiguousarray(a.transpose(2, 1, 0)))
    img.SetSpacing(SPACING)
    img.SetOrigin(ORIGIN)
    path = folder / "line.mha"
    sitk.WriteImage(img, str(path))
    return path


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """The line and cube converted with level sets and the combined file: (folder, manifest)."""
    tmp = tmp_path_factory.mktemp("levelset")
    manifest = api.convert(
        write_field(tmp), tmp / "out", level_set=True, combined=True, treat_as_labels=True
    )
    return tmp / "out", manifest


def _grids(folder: Path, manifest, label: int) -> dict:
    return {g.name: g for g in read_grids(folder / manifest.structure(label).file)}


def _value(grid, ijk) -> tuple[float, bool]:
    value, active = grid.getConstAccessor().probeValue(tuple(int(c) for c in ijk))
    return float(value), bool(active)


def _crossing(grid, start, axis: int, step: int = 1) -> float:
    """How far (voxels) from voxel ``start`` along ``axis`` (``step`` +1 or -1) the values
    first cross zero, interpolated linearly between voxel centres as trilinear sampling does
    on that line."""
    ijk = list(start)
    a, _ = _value(grid, ijk)
    assert a < 0
    for n in range(1, 10):
        ijk[axis] += step
        b, _ = _value(grid, ijk)
        if b >= 0:
            return n - 1 + a / (a - b)
        a = b
    raise AssertionError("no zero crossing")


def test_a_one_voxel_line_is_kept_by_its_level_set(converted):
    folder, manifest = converted
    grids = _grids(folder, manifest, LINE)
    assert sorted(grids) == sorted([GRID_NAME, LEVEL_SET_NAME])
    density, surface = grids[GRID_NAME], grids[LEVEL_SET_NAME]
    # why the level set exists: the smoothed line never reaches density 0.5 (the README's
    # numbers: 0.44 for a straight 1-voxel line, 0.30 for a lone voxel, at sigma 0.6)
    assert density.evalMinMax()[1] == pytest.approx(0.44, abs=0.01)
    lone = density_block(LabelVoxels(9, np.array([5 + 11 * (5 + 11 * 5)])), (11, 11, 11), 0.6,
                         np.eye(4))  # fmt: skip
    assert float(lone.values.max()) == pytest.approx(0.30, abs=0.01)
    vdb = openvdb()
    assert surface.gridClass == vdb.GridClass.LEVEL_SET
    assert surface.background == pytest.approx(vdb.LEVEL_SET_HALF_WIDTH * max(SPACING))
    for i in range(4, 28):
        value, active = _value(surface, (i, LINE_J, LINE_K))
        assert active and value < 0
    # the line's surface is half a voxel from its centre on every side across it
    middle = (16, LINE_J, LINE_K)
    for step in (1, -1):
        assert _crossing(surface, middle, 1, step) == pytest.approx(0.5, abs=1e-6)  # exact
        assert abs(_crossing(surface, middle, 2, step) - 0.5) <= 0.5


def test_level_set_values_are_exact_distances_in_mm_to_the_voxel_boundary(converted):
    folder, manifest = converted
    surface = _grids(folder, manifest, CUBE)[LEVEL_SET_NAME]
    sx, sy, sz = SPACING
    i0, j0, k0 = CUBE_LO[0] + 16, CUBE_LO[1], CUBE_LO[2]
    mid_j, mid_k = j0 + 3, k0 + 3
    cases = [
        ((i0, mid_j, mid_k), -0.5 * sx),  # inside, next to the face at i0 - 1/2
        ((i0 - 1, mid_j, mid_k), 0.5 * sx),  # outside, across that face
        ((i0 - 2, mid_j, mid_k), 1.5 * sx),
        ((i0 - 1, j0 - 1, mid_k), math.hypot(0.5 * sx, 0.5 * sy)),  # beside an edge
        ((i0 - 1, j0 - 1, k0 - 1), math.sqrt((0.5 * sx) ** 2 + (0.5 * sy) ** 2 + (0.5 * sz) ** 2)),
        ((i0 + 2, mid_j, k0), -0.5 * sz),  # the coarse axis: half of 1 mm
        ((i0 + 2, mid_j, k0 - 1), 0.5 * sz),
        ((i0 + 2, j0 + 2, k0 + 2), -min(2.5 * sx, 2.5 * sy, 2.5 * sz)),
    ]
    for ijk, expected in cases:
        value, active = _value(surface, ijk)
        assert active, ijk
        assert value == pytest.approx(expected, abs=1e-6), ijk


def test_level_set_is_a_narrow_band_with_signed_background(converted):
    folder, manifest = converted
    grids = _grids(folder, manifest, CUBE)
    surface = grids[LEVEL_SET_NAME]
    band = surface.background
    lo, hi = surface.evalMinMax()  # of the active values: the band
    assert -band < lo < 0 < hi < band
    far, active = _value(surface, (0, 0, 0))
    assert far == pytest.approx(band) and not active
    line = _grids(folder, manifest, LINE)[LEVEL_SET_NAME]
    assert _value(line, (16, 0, 0)) == (pytest.approx(line.background), False)


def test_the_deep_interior_is_negative_background(tmp_path):
    """A structure thicker than the band: its core is inactive and -background (flood-filled),
    as OpenVDB's own level sets are."""
    import SimpleITK as sitk

    a = np.zeros((24, 24, 24), np.uint8)
    a[2:22, 2:22, 2:22] = 3
    img = sitk.GetImageFromArray(np.ascontiguousarray(a.transpose(2, 1, 0)))
    sitk.WriteImage(img, str(tmp_path / "block.mha"))
    manifest = api.convert(tmp_path / "block.mha", tmp_path / "out", level_set=True,
                           treat_as_labels=True)  # fmt: skip
    surface = _grids(tmp_path / "out", manifest, 3)[LEVEL_SET_NAME]
    assert surface.background == pytest.approx(3.0)  # 1 mm voxels, half width 3
    value, active = _value(surface, (12, 12, 12))
    assert value == pytest.approx(-3.0) and not active
    value, active = _value(surface, (2, 12, 12))  # the first voxel inside a face
    assert value == pytest.approx(-0.5) and active


def test_level_set_shares_the_density_transform_and_metadata(converted):
    folder, manifest = converted
    grids = _grids(folder, manifest, LINE)
    density, surface = grids[GRID_NAME], grids[LEVEL_SET_NAME]
    for ijk in [(0, 0, 0), (31, 0, 0), (0, 19, 0), (0, 0, 19), (5, 7, 11)]:
        assert surface.transform.indexToWorld(ijk) == pytest.approx(
            density.transform.indexToWorld(ijk), abs=1e-9
        )
    assert density.transform.indexToWorld((2, 0, 0)) == pytest.approx(
        (ORIGIN[0] + 2 * SPACING[0], ORIGIN[1], ORIGIN[2])
    )
    for key in ("label", "structure_name", "color", "voxel_count"):
        assert surface[key] == density[key]


def test_manifest_records_the_grids_of_every_file(converted, tmp_path):
    folder, _ = converted
    data = json.loads((folder / "atlas.json").read_text())
    assert data["level_set_half_width"] == 3
    for s in data["structures"]:
        assert s["grids"] == [GRID_NAME, LEVEL_SET_NAME]
        assert [g.name for g in read_grids(folder / s["file"])] == s["grids"]
    plain = api.convert(SAMPLE_LABELS, tmp_path / "plain", labels=[2, 5])
    data = json.loads((tmp_path / "plain" / "atlas.json").read_text())
    assert data["level_set_half_width"] is None
    assert [s["grids"] for s in data["structures"]] == [[GRID_NAME], [GRID_NAME]]
    assert all(s.combined_grids is None for s in plain.structures)


def test_combined_file_holds_each_density_and_level_set(converted):
    folder, manifest = converted
    combined = {g.name: g for g in read_grids(folder / "atlas.vdb")}
    vdb = openvdb()
    expected = []
    for s in manifest.structures:
        assert s.combined_grids == [s.name, f"{s.name}.{LEVEL_SET_NAME}"]
        expected += s.combined_grids
        assert combined[s.name].gridClass == vdb.GridClass.FOG_VOLUME
        assert combined[s.combined_grids[1]].gridClass == vdb.GridClass.LEVEL_SET
    assert sorted(combined) == sorted(expected)


def test_export_keeps_the_level_sets(converted, tmp_path):
    folder, _ = converted
    out = export_atlas(folder, tmp_path / "export")
    exported = json.loads((out / "atlas.json").read_text())
    names = {g.name for g in read_grids(out / "atlas.vdb")}
    for s in exported["structures"]:
        assert [g.name for g in read_grids(out / s["file"])] == [GRID_NAME, LEVEL_SET_NAME]
        assert set(s["combined_grids"]) <= names
    assert len(names) == 2 * len(exported["structures"])
    version = int.from_bytes((out / "atlas.vdb").read_bytes()[8:12], "little")
    assert exported["vdb_file_version"] == version == openvdb().FILE_FORMAT_VERSION


def test_command_line_level_set_and_half_help(tmp_path, capsys):
    code, out, err = run(capsys, "convert", str(SAMPLE_LABELS), "--colors", str(SAMPLE_COLORS),
                         "--labels", "2", "--level-set", "-o", str(tmp_path / "cli"))  # fmt: skip
    assert code == 0, err
    data = json.loads((tmp_path / "cli" / "atlas.json").read_text())
    (s,) = data["structures"]
    assert [g.name for g in read_grids(tmp_path / "cli" / s["file"])] == [GRID_NAME, "surface"]
    code, out, _ = run(capsys, "convert", "--help")
    assert code == 0
    flat = " ".join(out.split())
    assert "--half store 16-bit floats (files about a quarter smaller)" in flat
    assert "--level-set also a narrow-band signed distance grid" in flat


# --------------------------------------------------------------------------- render


def test_a_second_grid_does_not_change_the_render(tmp_path):
    """Blender's material reads ``density``: the level set beside it changes no pixel."""
    pytest.importorskip("bpy")
    images = []
    for level_set in (False, True):
        folder = tmp_path / f"atlas_{level_set}"
        api.convert(SAMPLE_LABELS, folder, colors=SAMPLE_COLORS, labels="2,4,5",
                    level_set=level_set)  # fmt: skip
        png = tmp_path / f"render_{level_set}.png"
        api.render(folder, png, size=(64, 64), preset="draft", view="superior")
        images.append(read_png(png)[..., :3].astype(int))
    plain, with_level_set = images
    assert (plain.min(-1) < 200).mean() > 0.05  # something rendered
    assert np.abs(plain - with_level_set).max() <= 1


def test_edited_look_export_keeps_the_level_sets(converted, tmp_path):
    """Blender's Export VDB with Edited Look rewrites the files: the level sets stay, and the
    manifest still says which grids each file holds."""
    pytest.importorskip("bpy")
    from label_volumes.addon.scene.export import StructureLook, export_edited

    folder, _ = converted
    looks = {
        LINE: StructureLook((1.0, 0.0, 0.0), 0.5, 1.0, True),
        CUBE: StructureLook((0.0, 1.0, 0.0), 0.5, 1.0, False),  # hidden: left out
    }
    out = export_edited(folder, tmp_path / "edited", looks)
    exported = json.loads((out / "atlas.json").read_text())
    (s,) = exported["structures"]
    grids = {g.name: g for g in read_grids(out / s["file"])}
    assert s["grids"] == [GRID_NAME, LEVEL_SET_NAME] == sorted(grids)
    assert grids[LEVEL_SET_NAME].gridClass == openvdb().GridClass.LEVEL_SET
    assert tuple(grids[GRID_NAME]["color_srgb"]) == (1.0, 0.0, 0.0)
    combined = sorted(g.name for g in read_grids(out / "atlas.vdb"))
    assert combined == sorted(s["combined_grids"]) == sorted([s["name"], s["name"] + ".surface"])


def test_a_chunked_ome_zarr_gets_the_same_level_set_as_a_field_in_memory(tmp_path):
    """The chunked path (grids/chunked.py) hands the same voxels over: the same distances."""
    import SimpleITK as sitk

    from zarr_fixtures import multiscales, write_ome_zarr3

    a = np.zeros((12, 10, 9), np.uint8)  # z, y, x as OME-Zarr stores it
    a[2:9, 3:7, 1:8] = 4
    a[5, 8, 1:8] = 6  # a 1-voxel line along x
    axes = [{"name": n, "type": "space", "unit": "millimeter"} for n in "zyx"]
    scale = [2.0, 1.0, 1.0]  # z coarser
    write_ome_zarr3(tmp_path / "img.ome.zarr", [a], multiscales(axes, [scale], [[0, 0, 0]]))
    chunked = api.convert(tmp_path / "img.ome.zarr", tmp_path / "chunked", level_set=True)
    img = sitk.GetImageFromArray(a)
    img.SetSpacing(scale[::-1])
    sitk.WriteImage(img, str(tmp_path / "img.mha"))
    memory = api.convert(tmp_path / "img.mha", tmp_path / "memory", level_set=True,
                         treat_as_labels=True)  # fmt: skip
    for label in (4, 6):
        grids = [
            _grids(tmp_path / name, m, label)[LEVEL_SET_NAME]
            for name, m in (("chunked", chunked), ("memory", memory))
        ]
        boxes = [g.evalActiveVoxelBoundingBox() for g in grids]
        assert boxes[0] == boxes[1]
        lo, hi = boxes[0]
        shape = tuple(h - low + 1 for low, h in zip(lo, hi, strict=True))
        arrays = [np.zeros(shape, np.float32) for _ in grids]
        for g, arr in zip(grids, arrays, strict=True):
            g.copyToArray(arr, ijk=lo)
        assert np.array_equal(arrays[0], arrays[1])
        assert grids[0].background == pytest.approx(3 * 2.0)

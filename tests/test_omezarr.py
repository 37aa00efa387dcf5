"""OME-Zarr label images (NGFF 0.4 with zarr, 0.5 written byte by byte): world positions and
colours at two pyramid levels, the level choice and its message, and the chunked grouping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.errors import ArgumentError, InputError
from label_volumes.convert.grids.chunked import ChunkedLabels, group_chunked, survey
from label_volumes.convert.grids.density import group_voxels, unravel
from label_volumes.convert.manifest import read_manifest
from label_volumes.convert.pipeline import ConvertOptions, convert
from label_volumes.convert.readers import read_label_field
from label_volumes.convert.readers.omezarr import BUDGET_ENV

from zarr_fixtures import multiscales, write_ome_zarr2, write_ome_zarr3

AXES = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
AXES_TCZYX = [{"name": "t", "type": "time"}, {"name": "c", "type": "channel"}, *AXES]
#: Level 0: (z, y, x) = (8, 12, 16) voxels of 2 x 1 x 0.5 um, offset by (100, 50, 10) um.
SCALE0, SHIFT0 = [2.0, 1.0, 0.5], [100.0, 50.0, 10.0]
COLORS = {"image-label": {"version": "0.4", "colors": [
    {"label-value": 3, "rgba": [255, 0, 0, 255]}, {"label-value": 7, "rgba": [0, 0, 255, 255]}],
    "properties": [{"label-value": 7, "class": "nucleus"}]}}  # fmt: skip


def _cells() -> np.ndarray:
    a = np.zeros((8, 12, 16), np.uint32)
    a[2:4, 4:8, 6:10] = 3  # a 2 x 4 x 4 box
    a[6, 10, 14] = 7
    a[0:2, 0:2, 0:2] = 5
    return a


def _levels(a: np.ndarray) -> tuple[list[np.ndarray], dict]:
    level1 = a[::2, ::2, ::2].copy()
    scales = [SCALE0, [2 * s for s in SCALE0]]
    shifts = [SHIFT0, [t + s / 2 for t, s in zip(SHIFT0, SCALE0, strict=True)]]
    return [a, level1], multiscales(AXES, scales, shifts)


@pytest.fixture(params=["ngff04", "ngff05"])
def cells(request, tmp_path: Path) -> Path:
    levels, ms = _levels(_cells())
    where = tmp_path / "image.ome.zarr" / "labels" / "cells"
    write = write_ome_zarr2 if request.param == "ngff04" else write_ome_zarr3
    return write(where, levels, ms, COLORS)


def _world_um(index_zyx: np.ndarray, level: int) -> np.ndarray:
    """World position in um of array indices (z, y, x) at a level: scale * index + translation."""
    f = 2**level
    scale = np.array(SCALE0) * f
    shift = np.array(SHIFT0) + (np.array(SCALE0) * (f - 1) / 2)
    return (np.asarray(index_zyx, float) * scale + shift)[:, ::-1]  # as x, y, z


@pytest.mark.parametrize("level", [0, 1])
def test_cells_convert_at_their_world_positions_in_mm_with_colours(cells, tmp_path, level):
    said: list[str] = []
    convert(cells, tmp_path / "out", ConvertOptions(level=level), info=said.append)
    voxels = ("16x12x8 voxels of 0.0005, 0.001, 0.002 mm", "8x6x4 voxels of 0.001, 0.002, 0.004 mm")
    assert said == [f"cells: pyramid level {level} of 2 ({voxels[level]}), as asked (--level)"]
    manifest = read_manifest(tmp_path / "out")
    a = _cells()[:: 2**level, :: 2**level, :: 2**level]
    assert [s.label for s in manifest.structures] == sorted(set(a.flat) - {0})
    for s in manifest.structures:
        index = np.argwhere(a == s.label)
        world_mm = _world_um(index, level) / 1000
        np.testing.assert_allclose(s.bbox_world, [world_mm.min(0), world_mm.max(0)], atol=1e-12)
        assert s.voxel_count == len(index)
    by_label = {s.label: s for s in manifest.structures}
    assert by_label[3].color == [1.0, 0.0, 0.0]
    assert by_label[3].name == "label_3"
    if level == 0:
        assert by_label[7].name == "nucleus"
        assert by_label[7].color == [0.0, 0.0, 1.0]
    assert manifest.spacing == pytest.approx([s * 2**level / 1000 for s in SCALE0[::-1]])


def test_default_level_is_the_finest_within_the_budget_and_says_so(cells, monkeypatch):
    monkeypatch.setenv(BUDGET_ENV, str(8 * 12 * 16 * 4 / 1e9 - 1e-9))  # level 0 just too big
    field = read_label_field(cells)
    assert field.dims == (8, 6, 4)
    assert field.notes == [
        "cells: pyramid level 1 of 2 (8x6x4 voxels of 0.001, 0.002, 0.004 mm), the finest that "
        f"fits the {8 * 12 * 16 * 4 / 1e9 - 1e-9:g} GB budget (${BUDGET_ENV}); choose another "
        "with --level or --voxel-size"
    ]
    monkeypatch.delenv(BUDGET_ENV)
    assert read_label_field(cells).dims == (16, 12, 8)


def test_voxel_size_picks_the_coarsest_level_no_coarser(cells):
    assert read_label_field(cells, voxel_size=0.003).dims == (16, 12, 8)  # level 1 is 0.004
    assert read_label_field(cells, voxel_size=0.004).dims == (8, 6, 4)


def test_level_out_of_range_and_both_choices_are_refused(cells):
    with pytest.raises(ArgumentError, match=r"--level 2: cells has levels 0 to 1"):
        read_label_field(cells, level=2)
    with pytest.raises(ArgumentError, match=r"--level and --voxel-size choose the same thing"):
        read_label_field(cells, level=0, voxel_size=0.01)


def test_the_image_group_names_its_label_images(cells):
    with pytest.raises(InputError, match=r"image\.ome\.zarr is an OME-Zarr image: give one of"):
        read_label_field(cells.parent.parent)
    with pytest.raises(InputError, match=r"labels is OME-Zarr labels: give one of .*\(cells\)"):
        read_label_field(cells.parent)


def test_time_and_channel_axes_of_one_entry_are_read(tmp_path):
    a = _cells()
    ms = multiscales(AXES_TCZYX, [[1, 1, *SCALE0]], [[0, 0, *SHIFT0]])
    path = write_ome_zarr2(tmp_path / "t.zarr", [a[None, None]], ms, chunks=(1, 1, 4, 4, 4))
    field = read_label_field(path)
    assert field.dims == (16, 12, 8)
    assert survey(field.labels).labels.tolist() == [3, 5, 7]


def test_int64_labels_within_uint32_are_read_and_negative_ones_refused(tmp_path):
    a = _cells().astype(np.int64)
    a[7, 11, 15] = 2**32 - 1
    levels, ms = _levels(a)
    path = write_ome_zarr2(tmp_path / "i.zarr", levels[:1], {**ms, "datasets": ms["datasets"][:1]})
    assert survey(read_label_field(path).labels).labels.tolist() == [3, 5, 7, 2**32 - 1]
    a[0, 0, 0] = -1
    bad = write_ome_zarr2(tmp_path / "n.zarr", [a], {**ms, "datasets": ms["datasets"][:1]})
    with pytest.raises(InputError, match=r"n\.zarr: label values outside 0 \.\. 4294967295"):
        survey(read_label_field(bad).labels)


class _Array:
    """An in-memory stand-in for a Zarr array (shape, dtype, chunks, slicing)."""

    def __init__(self, data: np.ndarray, chunks: tuple[int, int, int]):
        self.data, self.shape, self.dtype, self.chunks = data, data.shape, data.dtype, chunks

    def __getitem__(self, key):
        return self.data[key]


@pytest.mark.parametrize("reversed_axis", [None, 0, 2])
def test_chunked_grouping_gives_what_the_in_memory_grouping_gives(reversed_axis):
    rng = np.random.default_rng(4)
    kji = rng.integers(0, 40, size=(13, 11, 9)).astype(np.uint32)
    kji[kji < 25] = 0
    chunked = ChunkedLabels(_Array(kji, (4, 5, 3)))
    ijk = kji.transpose(2, 1, 0)
    if reversed_axis is not None:
        chunked = chunked.reversed(reversed_axis)
        index = [slice(None)] * 3
        index[reversed_axis] = slice(None, None, -1)
        ijk = ijk[tuple(index)]
    found = survey(chunked)
    expected = {g.label: np.sort(g.flat) for g in group_voxels(ijk)}
    assert found.labels.tolist() == sorted(expected)
    assert found.counts.tolist() == [len(expected[v]) for v in sorted(expected)]
    got = {g.label: np.sort(g.flat) for g in group_chunked(chunked, found)}
    assert sorted(got) == sorted(expected)
    for label, flat in expected.items():
        np.testing.assert_array_equal(got[label], flat)
    only = {g.label for g in group_chunked(chunked, found, {30, 31})}
    assert only == {30, 31}


def test_grouping_a_field_reversed_along_i_reads_it_without_a_copy():
    rng = np.random.default_rng(7)
    a = np.asfortranarray(rng.integers(0, 5, size=(7, 6, 5)).astype(np.uint32))
    view = a[::-1]  # what LabelField.right_handed gives
    for g in group_voxels(view):
        i, j, k = unravel(g.flat, view.shape)
        assert np.all(view[i, j, k] == g.label)
        assert g.count == int((a == g.label).sum())


def test_cli_level_labels_and_the_level_message(cells, tmp_path, capsys):
    from helpers import run

    out = tmp_path / "out"
    code, stdout, err = run(capsys, "convert", str(cells), "-o", str(out), "--level", "1",
                            "--labels", "3,5")  # fmt: skip
    assert code == 0, err
    assert "cells: pyramid level 1 of 2 (8x6x4 voxels of 0.001, 0.002, 0.004 mm)" in err
    assert stdout.startswith("wrote 2 structures")
    assert [s.label for s in read_manifest(out).structures] == [3, 5]
    code, _, err = run(capsys, "convert", str(cells), "-o", str(out), "--level", "0",
                       "--voxel-size", "0.01")  # fmt: skip
    assert code == 2
    assert err.strip().splitlines() == [
        "label-volumes convert: error: argument --voxel-size: not allowed with argument --level "
        "(see label-volumes convert --help)"
    ]
    assert [s.label for s in read_manifest(out).structures] == [3, 5]  # left as it was


def test_load_atlas_folder_in_blender_converts_an_ome_zarr(cells, blender, tmp_path, monkeypatch):
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    label_volumes.register()
    try:
        assert blender.ops.label_volumes.load_atlas(directory=str(cells)) == {"FINISHED"}
        items = blender.context.scene.label_volumes.atlas.label_volumes.structures
        assert [(i.label, i.name) for i in items] == [(3, "label_3"), (5, "label_5"),
                                                      (7, "nucleus")]  # fmt: skip
        assert tuple(items[0].color) == pytest.approx((1.0, 0.0, 0.0))
    finally:
        label_volumes.unregister()


def test_without_zarr_an_ome_zarr_is_refused_saying_what_to_install(cells, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "zarr", None)  # import zarr now raises ImportError
    with pytest.raises(InputError, match=r"reading OME-Zarr needs the 'zarr' package: pip inst"):
        read_label_field(cells)

"""The converter's grids and manifest, checked through OpenVDB and numpy on the sample."""

from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np
import pytest

from label_volumes.convert.errors import ArgumentError, InputError, OutputError
from label_volumes.convert.grids import density as grids
from label_volumes.convert.grids import smoothing
from label_volumes.convert.grids.smoothing import MAX_SMOOTH
from label_volumes.convert.manifest import GRID_NAME, SCHEMA_VERSION, read_manifest
from label_volumes.convert.pipeline import ConvertOptions, convert, parse_label_list
from label_volumes.convert.readers import read_label_field
from label_volumes.convert.vdb import openvdb

from helpers import SAMPLE_COLORS, SAMPLE_LABELS, dense, load_sample_truth, read_grids, truth_world


@pytest.fixture(scope="module")
def sample_truth():
    """The sample's label array and geometry straight from its generator."""
    return load_sample_truth()


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """The sample converted once with default options and --combined."""
    out = tmp_path_factory.mktemp("conv") / "atlas"
    result = convert(
        SAMPLE_LABELS,
        out,
        ConvertOptions(colors=SAMPLE_COLORS, combined=True),
    )
    return result


def test_group_voxels_counts_each_label_exactly():
    rng = np.random.default_rng(1)
    a = rng.choice([0, 0, 0, 3, 7, 300, 70000], size=(9, 8, 7)).astype(np.int32)
    a = np.asfortranarray(a)
    got = {g.label: g.count for g in grids.group_voxels(a)}
    want = {int(v): int((a == v).sum()) for v in np.unique(a) if v}
    assert got == want
    for g in grids.group_voxels(a):
        i, j, k = grids.unravel(g.flat, a.shape)
        assert np.all(a[i, j, k] == g.label)


@pytest.mark.parametrize("sigma", [0.0, 0.6, 1.5])
def test_smoothing_preserves_the_integral_and_range(sigma):
    block = np.zeros((30, 30, 30), np.float32)
    block[10:17, 10:20, 9:20] = 1  # at least the kernel radius from every side
    pad = smoothing.kernel_radius(sigma)
    assert pad >= (1 if sigma else 0)
    out = smoothing.smooth(block, sigma)
    assert out.sum() == pytest.approx(block.sum(), rel=1e-5)
    assert out.min() >= 0 and out.max() <= 1 + 1e-6
    if sigma:
        assert 0 < out[9, 15, 15] < 0.5 < out[10, 15, 15] < 1  # soft edge straddles the boundary


def test_every_structure_has_its_exact_voxel_count(converted, sample_truth):
    labels, _ = sample_truth
    manifest = converted.manifest
    want = {int(v): int((labels == v).sum()) for v in np.unique(labels) if v}
    assert {s.label: s.voxel_count for s in manifest.structures} == want
    assert converted.voxels == labels.astype(bool).sum()


def test_grid_integral_equals_voxel_count(converted):
    for s in converted.manifest.structures:
        (grid,) = read_grids(converted.out / s.file)
        values, _ = dense(grid)
        assert values.sum() == pytest.approx(s.voxel_count, rel=0.02), s.name
        assert values.min() >= 0 and values.max() <= 1


def test_grids_are_sparse_fog_volumes_with_metadata(converted):
    s = converted.manifest.structure(300)
    (grid,) = read_grids(converted.out / s.file)
    assert grid.name == GRID_NAME
    assert grid.gridClass == openvdb().GridClass.FOG_VOLUME
    assert grid["label"] == 300
    assert grid["structure_name"] == "corpus_callosum" == s.name
    table = (250 / 255, 222 / 255, 96 / 255)  # data/sample_colors.txt: 300,corpus_callosum,...
    assert grid["color"] == pytest.approx(table) and s.color == pytest.approx(table)
    assert grid["source"] == "sample_labels.mha"
    values, _ = dense(grid)
    active = grid.activeVoxelCount()
    assert s.voxel_count <= active < values.size  # a shell of soft voxels, not the whole box
    assert grid.background == 0


def test_transform_puts_voxels_where_the_file_says(converted, sample_truth):
    """Every voxel of a structure maps, through the grid's transform, onto a dense grid voxel."""
    labels, geometry = sample_truth
    s = converted.manifest.structure(1024)
    (grid,) = read_grids(converted.out / s.file)
    acc = grid.getConstAccessor()
    ijk = np.argwhere(labels == 1024)
    assert len(ijk) == 50
    for world in truth_world(geometry, ijk):
        index = np.array(grid.transform.worldToIndex(tuple(world)))
        assert index == pytest.approx(np.rint(index), abs=1e-4)
        assert acc.getValue(tuple(int(v) for v in np.rint(index))) > 0.3


def test_bbox_world_bounds_the_voxel_centres_tightly(converted, sample_truth):
    labels, geometry = sample_truth
    for s in converted.manifest.structures:
        world = truth_world(geometry, np.argwhere(labels == s.label))
        assert np.allclose(s.bbox_world, [world.min(0), world.max(0)], atol=1e-6), s.name


def test_manifest_records_geometry_and_provenance(converted, sample_truth):
    """The sample mirrors: the grids are right-handed, the file's own matrix is recorded."""
    _, geometry = sample_truth
    data = json.loads((converted.out / "atlas.json").read_text())
    assert data["schema_version"] == SCHEMA_VERSION == 3
    assert data["units"] == "mm"
    assert data["dims"] == [96, 80, 64]
    assert data["spacing"] == pytest.approx([0.8, 0.8, 1.2])
    assert data["source"]["sha256"] == hashlib.sha256(SAMPLE_LABELS.read_bytes()).hexdigest()
    assert data["source"]["path"].endswith("sample_labels.mha")
    file_m = np.asarray(data["file_index_to_world"])
    assert file_m[:3, 3] == pytest.approx(geometry["origin"])
    assert np.linalg.det(file_m[:3, :3]) == pytest.approx(-0.8 * 0.8 * 1.2)
    assert data["reversed_axis"] == 0
    m = np.asarray(data["index_to_world"])
    assert np.linalg.det(m[:3, :3]) == pytest.approx(0.8 * 0.8 * 1.2)
    # grid voxel 0 along i is the file's last voxel along i; the other axes are the file's
    last = truth_world(geometry, np.array([[95, 0, 0]]))[0]
    assert m[:3, 3] == pytest.approx(last)
    assert data["origin"] == pytest.approx(last)
    assert m[:3, 1:3] == pytest.approx(file_m[:3, 1:3])
    assert m[:3, 0] == pytest.approx(-file_m[:3, 0])
    assert len(data["structures"]) == 12
    first = data["structures"][0]
    assert {"label", "name", "color", "file", "voxel_count", "bbox_world"} <= set(first)
    # a flat label field: no hierarchy, no groups
    assert (first["acronym"], first["parent"], first["id_path"]) == (None, None, None)
    assert data["groups"] == []
    assert first["name"] == "left_cerebral_cortex"  # data/sample_colors.txt, label 2
    assert read_manifest(converted.out).structure(2).name == first["name"]


def test_combined_file_holds_every_structure_by_name(converted):
    combined = read_grids(converted.out / "atlas.vdb")
    names = sorted(g.name for g in combined)
    assert names == sorted(s.name for s in converted.manifest.structures)
    assert all(g.activeVoxelCount() > 0 for g in combined)


def test_half_floats_are_stored_as_16_bit(tmp_path, converted):
    result = convert(SAMPLE_LABELS, tmp_path / "half", ConvertOptions(half=True, labels={2, 5}))
    full_files = [converted.out / converted.manifest.structure(n).file for n in (2, 5)]
    half_files = [result.out / result.manifest.structure(n).file for n in (2, 5)]
    for full_file, half_file in zip(full_files, half_files, strict=True):
        (full,) = read_grids(full_file)
        (half,) = read_grids(half_file)
        a, lo = dense(full)
        b, lo_half = dense(half)
        assert lo == lo_half
        assert np.array_equal(b, a.astype(np.float16).astype(np.float32))
        assert not np.array_equal(a, b)  # values really were rounded
        assert half_file.stat().st_size < 0.85 * full_file.stat().st_size


def test_label_subset_and_hard_edges(tmp_path, sample_truth):
    labels, _ = sample_truth
    result = convert(SAMPLE_LABELS, tmp_path / "sub", ConvertOptions(smooth=0, labels={40, 41}))
    assert [s.label for s in result.manifest.structures] == [40, 41]
    assert [s.name for s in result.manifest.structures] == ["label_40", "label_41"]  # no table
    (grid,) = read_grids(result.out / result.manifest.structure(40).file)
    values, _ = dense(grid)
    assert set(np.unique(values)) == {0.0, 1.0}
    assert grid.activeVoxelCount() == (labels == 40).sum()


def test_parse_label_list():
    assert parse_label_list("1,4,10-12") == {1, 4, 10, 11, 12}
    assert parse_label_list(" 7 - 8 ") == {7, 8}
    for bad, message in [
        ("a", "'a' is not a label"),
        ("3-1", "'3-1' runs backwards"),
        ("0", "0 is the background"),
        ("1,,2", "'' is not a label"),
        ("-4", "'-4' is not a label"),
        ("", "empty list"),
        ("1-2000000", "spans more than 1,000,000 labels"),
    ]:
        with pytest.raises(ArgumentError, match=re.escape(message)) as info:
            parse_label_list(bad)
        assert info.value.exit_code == 2


@pytest.mark.parametrize("sigma", [math.nan, math.inf, -0.1, MAX_SMOOTH + 0.1])
def test_unusable_smoothing_is_an_argument_error_before_anything_is_read(tmp_path, sigma):
    with pytest.raises(ArgumentError, match=r"^--smooth .*: give 0 \(hard edges\) or a sigma"):
        convert(tmp_path / "not read.mha", tmp_path / "out", ConvertOptions(smooth=sigma))
    assert list(tmp_path.iterdir()) == []


def test_output_folder_not_empty_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(OutputError) as info:
        convert(SAMPLE_LABELS, out)
    assert str(info.value) == f"output folder is not empty: {out} (use --force to replace it)"
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    convert(SAMPLE_LABELS, out, ConvertOptions(force=True, labels={1024}))
    assert sorted(p.name for p in out.iterdir()) == ["atlas.json", "structures"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary siblings left


def test_failure_midway_leaves_output_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "out"
    convert(SAMPLE_LABELS, out, ConvertOptions(labels={1024}))
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    calls = []
    real_write = openvdb().write

    def flaky_write(path, grids):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(28, "No space left on device", path)
        real_write(path, grids=grids)

    monkeypatch.setattr(openvdb(), "write", flaky_write)
    with pytest.raises(OSError, match="No space"):
        convert(SAMPLE_LABELS, out, ConvertOptions(force=True))
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_all_background_field_is_refused(tmp_path):
    import SimpleITK as sitk

    path = tmp_path / "empty.mha"
    sitk.WriteImage(sitk.Image([5, 4, 3], sitk.sitkInt16), str(path))
    with pytest.raises(InputError) as info:
        convert(path, tmp_path / "out")
    assert str(info.value) == f"{path}: every voxel is background (0): no labels to convert"
    assert not (tmp_path / "out").exists()


def test_reader_and_converter_agree_on_geometry(converted):
    field = read_label_field(SAMPLE_LABELS)
    assert np.allclose(converted.manifest.file_index_to_world, field.index_to_world())
    assert np.allclose(converted.manifest.index_to_world, field.right_handed().index_to_world())


def test_cancelled_conversion_leaves_nothing(tmp_path):
    from label_volumes.convert.pipeline import iter_convert

    steps = iter_convert(SAMPLE_LABELS, tmp_path / "out")
    first = next(steps)
    assert first[0] == 0 and first[1] == 12
    assert next(steps)[0] == 1
    steps.close()  # what the Blender operator does on Esc
    assert list(tmp_path.iterdir()) == []


@pytest.mark.seed
def test_seed_atlas_converts_faithfully(seed_atlas, tmp_path):
    result = convert(
        seed_atlas / "brain_segmentation.mha",
        tmp_path / "seed",
        ConvertOptions(colors=seed_atlas / "colorfile.txt"),
    )
    structures = result.manifest.structures
    assert len(structures) == 149
    assert result.voxels == 10_401_976
    lo = np.min([s.bbox_world[0] for s in structures], axis=0)
    hi = np.max([s.bbox_world[1] for s in structures], axis=0)
    # the seed README's world box of the non-zero voxels
    assert lo == pytest.approx([-82, -66, 188]) and hi == pytest.approx([97.5, 86.5, 317.5])
    ventricle = result.manifest.structure(2)
    assert ventricle.name == "left_lateral_ventricle"
    assert ventricle.color == pytest.approx([88 / 255, 106 / 255, 215 / 255])
    for s in (ventricle, structures[0], max(structures, key=lambda s: s.voxel_count)):
        (grid,) = read_grids(result.out / s.file)
        values, _ = dense(grid)
        assert values.sum() == pytest.approx(s.voxel_count, rel=0.02)

"""BrainGlobe atlas folders of both layouts: names, acronyms, colours, the hierarchy, world
positions in mm (RAS), and label ids beyond int32 through grids, manifest and selectors.

The fixtures are written by test code (tests/zarr_fixtures.py) from brainglobe-atlasapi's
``descriptors.py`` and writers; see that module."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.errors import InputError
from label_volumes.convert.manifest import read_manifest
from label_volumes.convert.pipeline import convert
from label_volumes.convert.readers import format_of, read_label_field
from label_volumes.convert.vdb import openvdb

from zarr_fixtures import (
    RESOLUTION_UM,
    SHAPE,
    STRUCTURES,
    bg_annotation,
    write_brainglobe_classic,
    write_brainglobe_v3,
)

NAMES = {i: n for i, _, n, _, _ in STRUCTURES}
ACRONYMS = {i: a for i, a, _, _, _ in STRUCTURES}
COLORS = {i: c for i, _, _, c, _ in STRUCTURES}
PATHS = {i: p for i, _, _, _, p in STRUCTURES}


@pytest.fixture(params=["classic", "v3"])
def atlas_folder(request, tmp_path: Path) -> Path:
    if request.param == "classic":
        return write_brainglobe_classic(tmp_path / "test_mouse_10um_v1.2")
    return write_brainglobe_v3(tmp_path / "brainglobe")


def _expected_world(index: np.ndarray) -> np.ndarray:
    """RAS mm of array indices (a, s, r) of an asr atlas, left-posterior-inferior corner at 0."""
    a, s, r = (np.asarray(index, float).reshape(-1, 3)[:, n] for n in range(3))
    na, ns, nr = SHAPE
    ra, rs, rr = (v / 1000 for v in RESOLUTION_UM)
    return np.stack([(nr - 1 - r) * rr, (na - 1 - a) * ra, (ns - 1 - s) * rs], axis=1)


def test_both_layouts_are_detected_as_brainglobe(atlas_folder: Path) -> None:
    assert format_of(atlas_folder).name == "BrainGlobe atlas"


def test_every_voxel_is_at_its_ras_position_in_mm(atlas_folder: Path) -> None:
    field = read_label_field(atlas_folder)
    assert field.space == "RAS"
    assert "world x right, y anterior, z superior" in field.notes[0]
    annotation = bg_annotation()
    labels = field.labels if isinstance(field.labels, np.ndarray) else None
    if labels is None:  # version 3: chunked; read it whole for the check
        from label_volumes.convert.chunked import survey

        assert survey(field.labels).labels.tolist() == sorted(set(annotation.flat) - {0})
        labels = np.zeros(field.dims, np.uint32)
        for slab in field.labels.slabs():
            for (i0, j0, k0), block in slab:
                ni, nj, nk = block.shape
                labels[i0 : i0 + ni, j0 : j0 + nj, k0 : k0 + nk] = block
    for index in np.argwhere(annotation):
        ijk = index[::-1]  # i is the last array axis
        assert labels[tuple(ijk)] == annotation[tuple(index)]
        np.testing.assert_allclose(field.world_of(ijk), _expected_world(index), atol=1e-9)


def test_conversion_keeps_names_acronyms_colours_and_the_tree(atlas_folder, tmp_path) -> None:
    result = convert(atlas_folder, tmp_path / "out")
    manifest = read_manifest(tmp_path / "out")
    annotation = bg_annotation()
    present = sorted(int(v) for v in set(annotation.flat) - {0})
    assert [s.label for s in manifest.structures] == present
    for s in manifest.structures:
        assert s.name == NAMES[s.label]
        assert s.acronym == ACRONYMS[s.label]
        assert s.id_path == PATHS[s.label]
        assert s.parent == PATHS[s.label][-2]
        assert [round(c * 255) for c in s.color] == COLORS[s.label]
        assert s.voxel_count == int((annotation == s.label).sum())
        world = _expected_world(np.argwhere(annotation == s.label))
        np.testing.assert_allclose(s.bbox_world, [world.min(0), world.max(0)], atol=1e-9)
    # parents without voxels of their own are groups, root first
    assert [(g.label, g.acronym, g.parent) for g in manifest.groups] == [
        (997, "root", None), (8, "grey", 997), (315, "Isocortex", 8)
    ]  # fmt: skip
    assert manifest.groups[2].id_path == [997, 8, 315]
    assert result.manifest.structure(614454277).name == "Secondary motor area, deep"


def test_ids_beyond_int32_reach_grid_files_and_metadata(atlas_folder, tmp_path) -> None:
    convert(atlas_folder, tmp_path / "out")
    manifest = read_manifest(tmp_path / "out")
    for label in (614454277, 3_000_000_000):
        s = manifest.structure(label)
        assert s.file.startswith(f"structures/{label}_")
        grid = openvdb().readAll(str(tmp_path / "out" / s.file))[0][0]
        assert int(grid["label"]) == label
        assert grid["structure_name"] == NAMES[label]
    data = json.loads((tmp_path / "out" / "atlas.json").read_text())
    assert 3_000_000_000 in [s["label"] for s in data["structures"]]


def test_v3_atlas_folder_one_level_up_reads_the_newest_version(tmp_path: Path) -> None:
    atlas = write_brainglobe_v3(tmp_path / "bg")
    field = read_label_field(atlas.parent)  # atlases/test_mouse_10um
    assert field.dims == SHAPE[::-1]


def test_v3_without_its_terminology_is_refused_naming_it(tmp_path: Path) -> None:
    atlas = write_brainglobe_v3(tmp_path / "bg")
    (tmp_path / "bg/terminologies/test-mouse-terminology/1_0/terminology.csv").unlink()
    with pytest.raises(InputError, match=r"manifest\.json: the atlas's terminology\.csv is mis"):
        read_label_field(atlas)


def test_classic_whose_shape_disagrees_is_refused(tmp_path: Path) -> None:
    folder = write_brainglobe_classic(tmp_path / "atlas")
    meta = json.loads((folder / "metadata.json").read_text())
    meta["shape"] = [9, 9, 9]
    (folder / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"annotation\.tiff holds \[6, 5, 4\] voxels, metadata"):
        read_label_field(folder)


def test_bad_orientation_is_refused(tmp_path: Path) -> None:
    folder = write_brainglobe_classic(tmp_path / "atlas")
    meta = json.loads((folder / "metadata.json").read_text())
    meta["orientation"] = "aar"
    (folder / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"orientation 'aar' is not like 'asr'"):
        read_label_field(folder)

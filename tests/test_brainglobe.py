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
        from label_volumes.convert.grids.chunked import survey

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
    from label_volumes.convert.readers import stem

    assert stem(atlas) == "test_mouse_10um_1_0"  # the name of its cache folder and collection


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


# --------------------------------------------------------------------------- in Blender


def test_selectors_take_a_subtree_by_acronym_or_name(blender, tmp_path) -> None:
    from label_volumes.addon.scene import atlas as atlas_mod

    convert(write_brainglobe_classic(tmp_path / "atlas"), tmp_path / "out")
    a = atlas_mod.load_atlas(tmp_path / "out")
    assert sorted(a.structures) == [385, 985, 1009, 614454277, 3_000_000_000]

    def labels(selector: str) -> list[int]:
        return sorted(int(o["lv_label"]) for o in atlas_mod.structures_matching(a, selector))

    cortex = [385, 985, 614454277]
    assert labels("Isocortex/**") == cortex  # a group, by acronym
    assert labels("isocortex/**") == cortex
    assert labels("Basic cell groups and regions/**") == cortex  # by name
    assert labels("root/**") == [385, 985, 1009, 614454277, 3_000_000_000]
    assert labels("VISp/**") == [385]  # a structure without children: itself
    assert labels("VISp") == [385]  # an acronym
    assert labels("Primary*/**") == [385, 985]
    assert labels("3000000000") == [3_000_000_000]
    assert labels("nothing/**") == []


def test_a_brainglobe_folder_loads_through_the_cache(blender, tmp_path, monkeypatch) -> None:
    from label_volumes.addon.scene import atlas as atlas_mod

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    folder = write_brainglobe_v3(tmp_path / "bg")
    a = atlas_mod.load(folder)
    assert a.folder.parent == (tmp_path / "cache").resolve()
    assert a.structures[614454277].name == "Secondary motor area, deep"
    assert int(a.structures[3_000_000_000]["lv_label"]) == 3_000_000_000
    assert [g.acronym for g in a.manifest.groups] == ["root", "grey", "Isocortex"]


@pytest.fixture
def addon_tree(blender, tmp_path, monkeypatch):
    """The add-on registered, a BrainGlobe atlas loaded through Load Atlas Folder."""
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    label_volumes.register()
    folder = write_brainglobe_classic(tmp_path / "test_mouse_10um_v1.2")
    assert blender.ops.label_volumes.load_atlas(directory=str(folder)) == {"FINISHED"}
    yield blender.context.scene.label_volumes.atlas.label_volumes
    label_volumes.unregister()


def _rows(settings) -> list[tuple[str, int, bool]]:
    return [(item.acronym, item.depth, item.is_group) for item in settings.structures]


def test_panel_list_is_the_tree_with_groups(addon_tree) -> None:
    from label_volumes.addon.properties.tree import item_label

    # children in name order: "Primary motor area" before "Primary visual area"
    assert _rows(addon_tree) == [
        ("root", 0, True), ("grey", 1, True), ("Isocortex", 2, True), ("MOp", 3, False),
        ("VISp", 3, False), ("MOs6x", 3, False), ("BIG", 1, False), ("fiber tracts", 1, False),
    ]  # fmt: skip
    assert [item_label(i) for i in addon_tree.structures][-2] == 3_000_000_000
    assert addon_tree.structures[2].object is None and addon_tree.structures[3].object is not None


def _shown(settings, filter_name: str = "") -> list[str]:
    from types import SimpleNamespace

    from label_volumes.addon.ui.panel import LABEL_VOLUMES_UL_structures

    ul = SimpleNamespace(filter_name=filter_name, bitflag_filter_item=1 << 30,
                         use_filter_invert=False, use_filter_sort_alpha=False)  # fmt: skip
    flags, _ = LABEL_VOLUMES_UL_structures.filter_items(ul, None, settings, "structures")
    return [i.acronym for i, f in zip(settings.structures, flags, strict=True) if f]


def test_collapsing_hides_the_subtree_and_a_filter_finds_through_it(addon_tree) -> None:
    addon_tree.structures[1].expanded = False  # grey
    assert _shown(addon_tree) == ["root", "grey", "BIG", "fiber tracts"]
    assert _shown(addon_tree, "primary") == ["MOp", "VISp"]  # by name, collapsed or not
    assert _shown(addon_tree, "MOs6") == ["MOs6x"]  # by acronym
    addon_tree.structures[1].expanded = True
    assert len(_shown(addon_tree)) == 8


def test_subtree_opacity_and_visibility_in_one_step(addon_tree, blender) -> None:
    items = {i.acronym: i for i in addon_tree.structures}
    addon_tree.selection_opacity = 0.05
    index = list(addon_tree.structures).index(items["Isocortex"])
    ops = blender.ops.label_volumes
    assert ops.subtree_look(index=index, action="OPACITY") == {"FINISHED"}
    assert ops.subtree_look(index=index, action="HIDE") == {"FINISHED"}
    for acronym in ("VISp", "MOp", "MOs6x"):
        assert items[acronym].opacity == pytest.approx(0.05)
        assert not items[acronym].visible and items[acronym].object.hide_render
    assert items["fiber tracts"].visible
    assert items["fiber tracts"].opacity != pytest.approx(0.05)
    addon_tree.active_index = 0  # root: everything, through the active item
    assert ops.subtree_look(action="SHOW") == {"FINISHED"}
    assert all(i.visible for i in addon_tree.structures if not i.is_group)


@pytest.mark.render
def test_render_a_brainglobe_folder_with_a_subtree_hidden(tmp_path, capsys, monkeypatch) -> None:
    from helpers import read_rgb_levels, run

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    folder = write_brainglobe_classic(tmp_path / "test_mouse_10um_v1.2")
    common = ["--size", "48", "48", "--unit-distance", "0.01", "--opacity", "0.9",
              "--preset", "draft", "--view", "superior"]  # fmt: skip
    shown, hidden = tmp_path / "shown.png", tmp_path / "hidden.png"
    assert run(capsys, "render", str(folder), "-o", str(shown), *common)[0] == 0
    code, _, err = run(capsys, "render", str(folder), "-o", str(hidden), *common,
                       "--structure", "root/**=hidden")  # fmt: skip
    assert code == 0, err
    coloured = lambda png: int((np.abs(read_rgb_levels(png) - 255).max(-1) > 8).sum())  # noqa: E731
    assert coloured(shown) > 20
    assert coloured(hidden) == 0


def test_without_tifffile_a_classic_atlas_is_refused_saying_what_to_install(tmp_path, monkeypatch):
    import sys

    folder = write_brainglobe_classic(tmp_path / "atlas")
    monkeypatch.setitem(sys.modules, "tifffile", None)
    with pytest.raises(InputError, match=r"annotation\.tiff needs the 'tifffile' package: pip"):
        read_label_field(folder)

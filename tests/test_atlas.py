"""Loading converted atlases into Blender: objects, hierarchy, replacement, cache, errors."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from label_volumes.addon.scene import atlas as atlas_mod
from label_volumes.addon.scene.look import set_structure_look
from label_volumes.convert.colors import srgb_to_linear
from label_volumes.convert.errors import InputError
from label_volumes.convert.pipeline import ConvertOptions, convert

from helpers import SAMPLE_COLORS, SAMPLE_LABELS


@pytest.fixture(scope="module")
def sample_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("atlas") / "sample"
    convert(SAMPLE_LABELS, out, ConvertOptions(colors=SAMPLE_COLORS))
    return out


def test_one_volume_object_per_structure_under_a_millimetre_root(blender, sample_folder):
    a = atlas_mod.load_atlas(sample_folder)
    assert len(a.structures) == 12
    obj = a.structures[300]
    assert obj.name == "corpus_callosum" and obj["lv_label"] == 300
    assert obj.type == "VOLUME" and obj.data.grids.is_loaded
    assert [g.name for g in obj.data.grids] == ["density"]
    assert obj.parent == a.root and tuple(a.root.scale) == pytest.approx((0.001,) * 3)
    assert {o.data.materials[0] for o in a.structures.values()} == {a.material}
    assert set(a.collection.objects) == {a.root, *a.structures.values()}
    # colour from the table (data/sample_colors.txt: 300,corpus_callosum,250,222,96),
    # scene-linear in the shader property
    table = (250 / 255, 222 / 255, 96 / 255)
    assert tuple(obj["lv_color_srgb"]) == pytest.approx(table)
    assert tuple(obj["lv_color"]) == pytest.approx(srgb_to_linear(table))
    # the seed's 0.25, per the atlas's own unit distance: one voxel of 0.8 x 0.8 x 1.2 mm
    voxel = (0.8 * 0.8 * 1.2) ** (1 / 3)
    assert obj["lv_unit_distance_mm"] == pytest.approx(voxel)
    assert obj["lv_extinction"] == pytest.approx(-np.log(0.75) / voxel)


def test_world_position_is_atlas_mm_times_a_thousandth(blender, sample_folder):
    a = atlas_mod.load_atlas(sample_folder)
    blender.data.scenes[0].view_layers[0].update()
    s = a.manifest.structure(1024)
    obj = a.structures[1024]
    from mathutils import Vector

    corners = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
    lo, hi = np.asarray(s.bbox_world) * 0.001
    assert np.all(corners.min(0) <= lo + 1e-6) and np.all(corners.max(0) >= hi - 1e-6)
    # the leaf-node hull is at most one 8-voxel leaf (+ padding) bigger than the structure
    assert np.all(corners.max(0) - corners.min(0) < (hi - lo) + 0.001 * 2 * 8 * 1.3 + 1e-6)


def test_loading_again_replaces_the_atlas(blender, sample_folder):
    atlas_mod.load_atlas(sample_folder)
    counts = (len(blender.data.objects), len(blender.data.volumes), len(blender.data.materials))
    atlas_mod.load_atlas(sample_folder)
    assert (
        len(blender.data.objects),
        len(blender.data.volumes),
        len(blender.data.materials),
    ) == counts
    assert len([c for c in blender.data.collections if c.get("lv_atlas")]) == 1


def test_remove_atlas_leaves_nothing(blender, sample_folder):
    a = atlas_mod.load_atlas(sample_folder)
    from label_volumes.addon.scene import clip

    clip.add_clip_plane(a.root, (0, 0, 40), (0, 0, 1))
    atlas_mod.remove_atlas(sample_folder)
    assert len(blender.data.objects) == 0 and len(blender.data.volumes) == 0
    assert len(blender.data.materials) == 0 and len(blender.data.collections) == 0
    assert len(blender.data.node_groups) == 0 and len(blender.data.meshes) == 0


def test_label_field_is_converted_once_into_the_cache(blender, tmp_path, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    a = atlas_mod.load(SAMPLE_LABELS, SAMPLE_COLORS)
    assert a.folder.parent == tmp_path / "cache" and a.name == "sample_labels"
    manifest = a.folder / "atlas.json"
    stamp = manifest.stat().st_mtime_ns
    b = atlas_mod.load(SAMPLE_LABELS, SAMPLE_COLORS)
    assert b.folder == a.folder and manifest.stat().st_mtime_ns == stamp
    c = atlas_mod.load(SAMPLE_LABELS)  # another table: another cache entry
    assert c.folder != a.folder and c.structures[300].name == "label_300"


def test_not_an_atlas_folder(blender, tmp_path):
    with pytest.raises(InputError, match="not a converted atlas"):
        atlas_mod.load_atlas(tmp_path)


def test_missing_grid_file_leaves_nothing_half_built(blender, sample_folder, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(sample_folder, broken)
    victim = sorted((broken / "structures").iterdir())[-1]
    victim.unlink()
    with pytest.raises(
        InputError, match=rf"^the atlas's grid file is missing: {re.escape(str(victim))}$"
    ):
        atlas_mod.load_atlas(broken)
    assert len(blender.data.objects) == 0 and len(blender.data.volumes) == 0
    assert len(blender.data.collections) == 0 and len(blender.data.materials) == 0


def test_selectors(blender, sample_folder):
    a = atlas_mod.load_atlas(sample_folder)
    names = lambda sel: sorted(o.name for o in atlas_mod.structures_matching(a, sel))  # noqa: E731
    assert names("300") == ["corpus_callosum"]
    assert names("left_*") == [
        "left_caudate_nucleus", "left_cerebral_cortex", "left_lateral_ventricle",
        "left_white_matter",
    ]  # fmt: skip
    assert names("BRAINSTEM") == ["brainstem"]
    assert names("nothing*") == [] and names("7") == []


def test_structure_look_edits_change_properties_not_nodes(blender, sample_folder):
    from label_volumes.addon.scene.nodes import tree_snapshot

    a = atlas_mod.load_atlas(sample_folder)
    before = tree_snapshot(a.material.node_tree)
    set_structure_look(a.structures[2], alpha=0.5, unit_distance_mm=2.0)
    assert a.structures[2]["lv_extinction"] == pytest.approx(-np.log(0.5) / 2.0)
    assert tree_snapshot(a.material.node_tree) == before

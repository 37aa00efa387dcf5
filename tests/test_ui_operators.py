"""Editing an imported atlas through the add-on: property updates reaching the values the shader
reads, selecting structures and applying opacity, undo/redo, clip planes and boxes, the standard
camera views, and exporting the atlas as VDB.

Undo headless (measured with the bpy 5.0.1 wheel): ``bpy.ops.ed.undo()`` refuses to run until
``bpy.ops.ed.undo_push()`` has initialised the undo system ("Undo disabled at startup in
background-mode"); after that, operators called as the UI calls them (``undo=True``:
``bpy.ops.x("EXEC_DEFAULT", True, ...)``) push an undo step, and undo/redo restore RNA
properties, custom properties and added objects alike. Plain ``bpy.ops.x()`` from a script
pushes no undo step (Blender's rule for scripts).
"""

import json
import math
import shutil

import numpy as np
import pytest

import helpers
from helpers import structure_items as _items

addon = helpers.addon  # the shared fixtures (see helpers); loaded needs addon
loaded = helpers.loaded


# --- property updates -----------------------------------------------------------------------


def extinction(alpha: float, unit_distance_mm: float) -> float:
    """The extinction per mm of opacity ``alpha`` per ``unit_distance_mm`` (VTK's scalar opacity
    unit distance): transmittance 1 - alpha over that distance, -ln(1 - alpha) / distance."""
    return -math.log(1.0 - alpha) / unit_distance_mm


def test_property_updates_change_the_values_the_shader_reads(loaded):
    from label_volumes.addon.scene import volume_material as materials
    from label_volumes.convert.colors import srgb_to_linear

    root = loaded
    settings = root.label_volumes
    material = next(c for c in root.children if c.type == "VOLUME").data.materials[0]
    nodes_before = [(n.name, n.as_pointer()) for n in material.node_tree.nodes]
    item = _items(root)[13]
    obj = item.object

    item.color = (0.2, 0.4, 0.6)
    assert tuple(obj["lv_color_srgb"]) == pytest.approx((0.2, 0.4, 0.6), abs=1e-6)
    assert tuple(obj["lv_color"]) == pytest.approx(srgb_to_linear((0.2, 0.4, 0.6)), abs=1e-6)
    item.opacity = 0.6
    assert obj["lv_alpha"] == pytest.approx(0.6)
    voxel = (0.8 * 0.8 * 1.2) ** (1 / 3)  # the sample's own unit distance: one voxel
    assert obj["lv_extinction"] == pytest.approx(extinction(0.6, voxel))
    item.visible = False
    assert obj.hide_render and obj.hide_viewport
    item.visible = True
    assert not obj.hide_render
    item.clipped = False
    assert obj["lv_clipped"] == 0.0

    settings.unit_distance = 2.0
    for it in settings.structures:
        assert it.object["lv_unit_distance_mm"] == 2.0
        assert it.object["lv_extinction"] == pytest.approx(extinction(it.opacity, 2.0))
    settings.opacity = 0.1
    for it in settings.structures:
        assert it.opacity == pytest.approx(0.1)
        assert it.object["lv_alpha"] == pytest.approx(0.1)
        assert it.object["lv_extinction"] == pytest.approx(extinction(0.1, 2.0))
    assert obj["lv_clipped"] == 0.0  # atlas-wide opacity keeps per-structure toggles

    settings.shading = "lit"
    assert material.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 1.0
    assert materials.shading(material) == "lit"
    settings.edge_emphasis = 0.4
    assert material.node_tree.nodes[materials.EDGE_NODE].outputs[0].default_value == (
        pytest.approx(0.4)
    )
    settings.shading = "emission"
    assert material.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 0.0
    # Nothing was rebuilt: the very same nodes.
    assert [(n.name, n.as_pointer()) for n in material.node_tree.nodes] == nodes_before


def test_select_all_none_invert_and_apply_opacity(loaded):
    import bpy

    settings = loaded.label_volumes
    settings.name_filter = "left_*"
    bpy.ops.label_volumes.select_structures(action="ALL")
    chosen = {it.name for it in settings.structures if it.selected}
    assert chosen == {it.name for it in settings.structures if it.name.startswith("left_")}
    settings.name_filter = ""
    bpy.ops.label_volumes.select_structures(action="INVERT")
    chosen = {it.name for it in settings.structures if it.selected}
    assert len(chosen) == 8 and not any(n.startswith("left_") for n in chosen)
    settings.selection_opacity = 0.05
    assert bpy.ops.label_volumes.apply_opacity_selected() == {"FINISHED"}
    for it in settings.structures:
        assert it.opacity == pytest.approx(0.05 if it.selected else 0.25)
        assert it.object["lv_alpha"] == pytest.approx(it.opacity)
    bpy.ops.label_volumes.apply_opacity_selected(opacity=0.5)
    assert {round(it.opacity, 6) for it in settings.structures if it.selected} == {0.5}
    bpy.ops.label_volumes.select_structures(action="NONE")
    assert not any(it.selected for it in settings.structures)
    with pytest.raises(RuntimeError, match="no structure is selected"):
        bpy.ops.label_volumes.apply_opacity_selected()


def test_undo_restores_operator_and_property_edits(loaded):
    import bpy

    name = loaded.name

    def state():
        root = bpy.data.objects[name]
        first = root.label_volumes.structures[0]
        clips = [c.name for c in root.children if "lv_clip_kind" in c]
        return round(first.opacity, 6), round(first.object["lv_alpha"], 6), clips

    bpy.ops.ed.undo_push(message="start")  # initialises undo in background mode
    start = state()
    bpy.ops.label_volumes.select_structures("EXEC_DEFAULT", True, action="ALL")
    bpy.ops.label_volumes.apply_opacity_selected("EXEC_DEFAULT", True, opacity=0.8)
    assert state()[:2] == (0.8, 0.8)
    bpy.ops.ed.undo()
    assert state() == start  # the property and the object's custom property both
    bpy.ops.ed.redo()
    assert state()[:2] == (0.8, 0.8)

    bpy.ops.label_volumes.add_clip_plane("EXEC_DEFAULT", True)
    assert len(state()[2]) == 1
    bpy.ops.ed.undo()
    assert state()[2] == []

    bpy.data.objects[name].label_volumes.opacity = 0.1  # a panel edit, then its undo push
    bpy.ops.ed.undo_push(message="Opacity")
    assert state()[:2] == (0.1, 0.1)
    bpy.ops.ed.undo()
    assert state()[:2] == (0.8, 0.8)

    for cls in (bpy.types.LABEL_VOLUMES_OT_apply_opacity_selected,
                bpy.types.LABEL_VOLUMES_OT_add_clip_plane,
                bpy.types.LABEL_VOLUMES_OT_import_label_field):  # fmt: skip
        assert "UNDO" in cls.bl_options


# --- clips, camera, export ------------------------------------------------------------------


def test_clip_operators(loaded):
    import bpy

    from label_volumes.addon.scene import clip

    root = loaded
    assert bpy.ops.label_volumes.add_clip_plane(normal=(0.0, 0.0, 1.0)) == {"FINISHED"}
    assert bpy.ops.label_volumes.add_clip_box() == {"FINISHED"}
    bpy.ops.label_volumes.add_clip_box(min_mm=(-10, -10, 40), max_mm=(10, 10, 60), invert=True)
    clips = clip.clip_objects(root)
    assert [c["lv_clip_kind"] for c in clips] == ["box", "box", "plane"]
    box = clips[1]
    assert tuple(box.location) == pytest.approx((0.0, 0.0, 50.0)) and box["lv_clip_invert"] is True
    assert clips[0]["lv_clip_invert"] is False and clips[2]["lv_clip_invert"] is False
    plane = clips[2]
    assert bpy.context.view_layer.objects.active == box
    bpy.ops.label_volumes.invert_clip(name=plane.name)
    assert plane["lv_clip_invert"] is True
    bpy.ops.label_volumes.invert_clip(name=plane.name)
    assert plane["lv_clip_invert"] is False
    bpy.ops.label_volumes.remove_clip(name=plane.name)
    assert len(clip.clip_objects(root)) == 2
    with pytest.raises(RuntimeError, match="is not a clip object"):
        bpy.ops.label_volumes.remove_clip(name=root.name)


def test_standard_views_follow_the_atlas_orientation(loaded):
    import bpy

    from label_volumes.addon.scene.atlas import atlas_from_root

    atlas = atlas_from_root(loaded)
    assert atlas.manifest.space == "LPS"  # the sample: +x left, +y posterior
    lo, hi = atlas.bounds_mm()
    centre = np.add(lo, hi) / 2 * 0.001  # the root scales mm to m
    expected = {
        "left": (0, +1), "right": (0, -1), "posterior": (1, +1), "anterior": (1, -1),
        "superior": (2, +1), "inferior": (2, -1),
    }  # fmt: skip
    for view, (axis, sign) in expected.items():
        assert bpy.ops.label_volumes.standard_view(view=view) == {"FINISHED"}
        cam = bpy.context.scene.camera
        offset = np.array(cam.matrix_world.translation) - centre
        assert np.argmax(np.abs(offset)) == axis and np.sign(offset[axis]) == sign, view
    assert bpy.ops.label_volumes.frame_atlas() == {"FINISHED"}
    with pytest.raises(TypeError, match='enum "sideways" not found in'):
        bpy.ops.label_volumes.standard_view(view="sideways")


def test_export_vdb_writes_structures_and_combined(loaded, tmp_path):
    import bpy

    from label_volumes.addon.scene.objects import atlas_folder
    from label_volumes.convert.manifest import read_manifest
    from label_volumes.convert.vdb import openvdb

    src = atlas_folder(loaded)
    out = tmp_path / "export"
    assert bpy.ops.label_volumes.export_vdb(directory=str(out)) == {"FINISHED"}
    manifest = read_manifest(out)
    assert manifest.combined_file == "atlas.vdb"
    for s in manifest.structures:
        assert (out / s.file).read_bytes() == (src / s.file).read_bytes()
    grids, _meta = openvdb().readAll(str(out / "atlas.vdb"))
    assert sorted(g.name for g in grids) == sorted(s.name for s in manifest.structures)
    one = next(g for g in grids if g.name == "brainstem")
    assert (
        one.activeVoxelCount()
        == openvdb().read(str(src / manifest.structure(100).file), "density").activeVoxelCount()
    )
    assert json.loads((src / "atlas.json").read_text())["combined_file"] is None  # untouched
    with pytest.raises(RuntimeError, match="export folder is not empty"):
        bpy.ops.label_volumes.export_vdb(directory=str(out))
    assert bpy.ops.label_volumes.export_vdb(directory=str(out), overwrite=True) == {"FINISHED"}
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.export_vdb(directory=str(src))
    assert str(error.value) == f"Error: cannot export the atlas onto itself: {src}\n"
    # A failure (a grid file gone) leaves no partial folder and no output.
    broken = tmp_path / "broken"
    shutil.copytree(src, broken)
    (broken / manifest.structures[3].file).unlink()
    from label_volumes.convert.errors import InputError
    from label_volumes.convert.export import export_atlas

    with pytest.raises(InputError, match="the atlas's grid file is missing"):
        export_atlas(broken, tmp_path / "export2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "cache", "export"]


def test_frame_atlas_frames_what_is_visible(loaded):
    """Frame Atlas frames the structures that show: with all but one hidden, the camera comes
    closer and looks at that one."""
    import bpy

    from label_volumes.addon.scene.atlas import atlas_from_root
    from label_volumes.addon.scene.look import set_structure_look

    atlas = atlas_from_root(loaded)
    assert bpy.ops.label_volumes.frame_atlas() == {"FINISHED"}
    cam = bpy.context.scene.camera
    whole = np.array(cam.matrix_world.translation)
    smallest = min(atlas.manifest.structures, key=lambda s: s.voxel_count)
    for label, obj in atlas.structures.items():
        set_structure_look(obj, visible=label == smallest.label)
    assert bpy.ops.label_volumes.frame_atlas() == {"FINISHED"}
    world = np.array(atlas.atlas_to_world)  # atlas mm -> Blender world
    lo, hi = smallest.bbox_world
    target = (world @ np.append((np.add(lo, hi) / 2), 1.0))[:3]
    eye = np.array(cam.matrix_world.translation)
    forward = -np.array(cam.matrix_world.col[2][:3])
    to_target = (target - eye) / np.linalg.norm(target - eye)
    assert np.degrees(np.arccos(np.clip(forward @ to_target, -1, 1))) < 3.0
    centre = (world @ np.append(np.add(*atlas.bounds_mm()) / 2, 1.0))[:3]
    assert np.linalg.norm(eye - target) < 0.7 * np.linalg.norm(whole - centre)

"""Removing an atlas leaves nothing behind (issue 17, item 13): the Remove Atlas operator, and a
plain delete of the atlas root (X in the viewport, ``bpy.ops.object.delete()``), noticed by the
handlers of addon/properties/sync.py after the delete, after undo/redo and after loading a file.

Before, a deleted root stayed in the .blend with its hidden structures still in the scene, its
objects, volumes, material and clip node group (root and structures reference each other, so
orphan purge could not free them).
"""

from pathlib import Path

import pytest
from test_clip import delete_like_a_user

import helpers
from helpers import structure_items as _items

addon = helpers.addon  # the shared fixtures (see helpers)
loaded = helpers.loaded


def leftovers(bpy) -> dict[str, list[str]]:
    """Every datablock an atlas can leave (the scene's camera and lights are not the atlas's)."""
    kinds = ("objects", "volumes", "materials", "node_groups", "meshes", "collections")
    found = {kind: sorted(i.name for i in getattr(bpy.data, kind)) for kind in kinds}
    found["objects"] = sorted(o.name for o in bpy.data.objects if o.type not in ("CAMERA", "LIGHT"))
    return {kind: names for kind, names in found.items() if names}


def save_and_reopen(bpy, path: Path) -> None:
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))


def dress_up(bpy, root) -> None:
    """Everything an atlas can own: clips, surfaces (and their material), a hidden structure,
    a structure deleted by hand (unlinked, still in bpy.data)."""
    assert bpy.ops.label_volumes.add_clip_plane() == {"FINISHED"}
    assert bpy.ops.label_volumes.add_clip_box() == {"FINISHED"}
    assert bpy.ops.label_volumes.load_surfaces(look="both") == {"FINISHED"}
    items = _items(root)
    items[2].visible = False
    delete_like_a_user(bpy, items[300].object)
    found = leftovers(bpy)
    assert {"Clip Plane", "brainstem surface"} <= set(found["meshes"])
    assert {"sample_labels transfer function", "sample_labels root surfaces"} <= set(
        found["materials"]
    )
    assert found["node_groups"] and len(found["volumes"]) >= 12


def test_remove_atlas_leaves_no_datablock_behind(loaded, tmp_path, capfd):
    import bpy

    dress_up(bpy, loaded)
    assert bpy.ops.label_volumes.remove_atlas() == {"FINISHED"}
    assert "removed the atlas sample_labels (12 structures)" in capfd.readouterr().out
    assert leftovers(bpy) == {}
    assert bpy.context.scene.label_volumes.atlas is None
    assert not bpy.types.LABEL_VOLUMES_OT_remove_atlas.poll(bpy.context)  # nothing to remove
    save_and_reopen(bpy, tmp_path / "removed.blend")
    assert leftovers(bpy) == {}
    assert "UNDO" in bpy.types.LABEL_VOLUMES_OT_remove_atlas.bl_options


def test_remove_atlas_is_undoable(loaded):
    import bpy

    name = loaded.name
    before = leftovers(bpy)
    bpy.ops.ed.undo_push(message="start")  # initialises undo in background mode
    assert bpy.ops.label_volumes.remove_atlas("EXEC_DEFAULT", True) == {"FINISHED"}
    assert leftovers(bpy) == {}
    bpy.ops.ed.undo()
    root = bpy.data.objects[name]
    assert bpy.context.scene.label_volumes.atlas == root
    assert len(root.label_volumes.structures) == 12 and leftovers(bpy) == before


def test_removing_one_atlas_keeps_the_other(addon, tmp_path, sample_labels, sample_colors):
    from label_volumes import api
    from label_volumes.addon.scene import atlas as atlas_mod

    bpy = addon
    for name in ("two", "one"):
        api.convert(sample_labels, tmp_path / name, colors=sample_colors)
    two = atlas_mod.load_atlas(tmp_path / "two", name="two")
    alone = leftovers(bpy)
    one = atlas_mod.load_atlas(tmp_path / "one", name="one")
    assert atlas_mod.remove_atlas(tmp_path / "nothing") == 0  # no such atlas: nothing happens
    bpy.context.scene.label_volumes.atlas = one.root
    assert bpy.ops.label_volumes.remove_atlas() == {"FINISHED"}  # the panel's atlas
    assert leftovers(bpy) == alone  # every datablock of "two", nothing of "one"
    assert bpy.context.scene.label_volumes.atlas == two.root  # the panel shows the other
    assert alone["collections"] == ["two"] and len(alone["volumes"]) == 12
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.remove_atlas(name="brainstem")
    assert str(error.value) == "Error: 'brainstem' is not an atlas root\n"
    assert bpy.ops.label_volumes.remove_atlas(name=two.root.name) == {"FINISHED"}
    assert leftovers(bpy) == {}


def test_deleting_the_root_and_its_children_leaves_nothing(loaded, tmp_path):
    """Select the root and the children one can select (hidden ones cannot be), press X."""
    import bpy

    dress_up(bpy, loaded)
    view_layer = bpy.context.view_layer
    view_layer.update()
    for obj in view_layer.objects:
        obj.select_set(obj == loaded or obj.parent == loaded)
    view_layer.objects.active = loaded
    assert bpy.ops.object.delete() == {"FINISHED"}
    assert leftovers(bpy) == {}  # the hidden cortex too
    save_and_reopen(bpy, tmp_path / "deleted.blend")
    assert leftovers(bpy) == {}
    assert bpy.context.scene.label_volumes.atlas is None


def test_deleting_the_root_alone_is_undone_and_redone(loaded):
    import bpy

    name = loaded.name
    before = leftovers(bpy)
    bpy.ops.ed.undo_push(message="start")  # initialises undo in background mode
    bpy.ops.object.select_all(action="DESELECT")
    loaded.select_set(True)
    bpy.ops.object.delete("EXEC_DEFAULT", True)  # as the UI calls it: an undo step
    assert leftovers(bpy) == {}
    bpy.ops.ed.undo()
    root = bpy.data.objects[name]
    assert root.users_scene and len(root.label_volumes.structures) == 12
    assert leftovers(bpy) == before
    bpy.ops.ed.redo()  # the state right after the delete: the atlas goes again
    assert leftovers(bpy) == {}


def test_a_file_saved_with_a_deleted_root_opens_without_the_atlas(loaded, tmp_path):
    """A .blend saved by an earlier version (no handler) still holds the deleted atlas."""
    import bpy

    from label_volumes.addon.properties import sync

    sync.uninstall()
    try:
        delete_like_a_user(bpy, loaded)
        assert leftovers(bpy)["volumes"]  # nothing noticed the delete
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "old.blend"))
    finally:
        sync.install()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "old.blend"))
    assert leftovers(bpy) == {}


def test_an_object_of_ones_own_parented_to_the_root_stays_in_place(loaded):
    import bpy

    marker = bpy.data.objects.new("my marker", None)
    bpy.context.scene.collection.objects.link(marker)
    marker.parent = loaded
    marker.location = (10.0, 20.0, 30.0)  # atlas mm: the root scales them to metres
    bpy.context.view_layer.update()
    world = marker.matrix_world.translation.copy()
    assert bpy.ops.label_volumes.remove_atlas() == {"FINISHED"}
    assert leftovers(bpy) == {"objects": ["my marker"]}
    assert marker.parent is None
    assert tuple(marker.matrix_world.translation) == pytest.approx(tuple(world), abs=1e-7)
    assert tuple(world) == pytest.approx((0.01, 0.02, 0.03), abs=1e-7)

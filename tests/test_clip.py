"""Clip planes and boxes cut every structure in the shader, like a boolean, without rebuilds.

Two opaque 20 mm cubes, red at x = -20 mm and green at x = +20 mm (a 20 mm gap), seen along
+Y on black; a structure's visible size is its count of pixels of its colour.
"""

from __future__ import annotations

import math

import pytest

from label_volumes.addon.scene.look import set_structure_look

try:  # tests/ is on sys.path (no __init__.py): pytest's default import mode
    from test_materials import Scene, check_snapshot
except ImportError:  # pragma: no cover - if tests/ ever becomes a package
    from tests.test_materials import Scene, check_snapshot


@pytest.fixture
def two(blender, tmp_path):
    """The scene with the two blobs; returns (scene, left, right)."""
    s = Scene(blender, tmp_path)
    s.background((0.0, 0.0, 0.0))
    left = s.structure("Left", 20, (-20.0, 0.0, 0.0), color_srgb=(1.0, 0.0, 0.0), alpha=1.0)
    right = s.structure("Right", 20, (20.0, 0.0, 0.0), color_srgb=(0.0, 1.0, 0.0), alpha=1.0)
    return s, left, right


def counts(s: Scene) -> tuple[int, int]:
    """(red, green) pixel counts of a render: how much of each blob is visible."""
    px = s.render()
    return int((px[..., 0] > 0.2).sum()), int((px[..., 1] > 0.2).sum())


def test_plane_hides_the_blob_its_normal_points_away_from(two):
    from label_volumes.addon.scene import clip
    from label_volumes.addon.scene.nodes import tree_snapshot

    s, _, right = two
    red, green = counts(s)
    assert red > 80 and green > 80  # ~10 x 10 px each (20 mm at 2.08 mm / px)

    plane = clip.add_clip_plane(s.root, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert clip.clip_objects(s.root) == [plane]
    assert plane["lv_clip_kind"] == "plane" and plane.hide_render
    assert counts(s) == (0, green)  # keeps n . (p - o) >= 0: the +x side

    group_before = tree_snapshot(clip.clip_group(s.root))
    plane.location.x = 20.0  # onto the green blob's centre: no rebuild
    red2, green2 = counts(s)
    assert red2 == 0
    assert 0.4 * green < green2 < 0.65 * green

    plane.rotation_mode = "XYZ"
    plane.rotation_euler = (0.0, -math.pi / 2, 0.0)  # +Z now along -x: keeps x <= 20 mm
    red3, green3 = counts(s)
    assert red3 == red
    assert 0.4 * green < green3 < 0.65 * green
    assert tree_snapshot(clip.clip_group(s.root)) == group_before  # nothing was rebuilt

    set_structure_look(right, clipped=False)  # exempt: stays whole
    assert counts(s) == (red, green)

    clip.remove_clip(plane)
    assert clip.clip_objects(s.root) == []
    set_structure_look(right, clipped=True)
    assert counts(s) == (red, green)


def test_box_keeps_inside_invert_keeps_outside(two):
    from label_volumes.addon.scene import clip

    s, _, _ = two
    red, green = counts(s)
    box = clip.add_clip_box(s.root, (-40.0, -40.0, -40.0), (0.0, 40.0, 40.0))
    assert tuple(box.location) == pytest.approx((-20.0, 0.0, 0.0))
    assert counts(s) == (red, 0)
    clip.set_clip_invert(box, True)
    assert counts(s) == (0, green)
    box.location.x += 40.0  # moving the box needs no rebuild
    assert counts(s) == (red, 0)


def test_several_clips_multiply(two):
    from label_volumes.addon.scene import clip

    s, _, _ = two
    red, green = counts(s)
    clip.add_clip_box(s.root, (-40.0, -40.0, -40.0), (40.0, 40.0, 40.0))  # keeps both
    assert counts(s) == (red, green)
    clip.add_clip_plane(s.root, (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0))  # keeps x <= 0
    assert counts(s) == (red, 0)
    clip.add_clip_box(s.root, (0.0, -40.0, -40.0), (40.0, 40.0, 40.0))  # keeps x >= 0
    assert counts(s) == (0, 0)


def test_clip_group_snapshot(two):
    from label_volumes.addon.scene import clip
    from label_volumes.addon.scene.nodes import tree_snapshot

    s, _, _ = two
    group = clip.clip_group(s.root)
    assert s.material.node_tree.nodes["Clip Mask"].node_tree == group
    empty = tree_snapshot(group)
    assert empty["links"] == ["Keep All:Value -> Group Output:Socket_0"]
    clip.add_clip_plane(s.root, (0.0, 0.0, 5.0), (0.0, 0.0, -1.0), name="Clip Plane")
    clip.add_clip_box(s.root, (-10.0, -10.0, -10.0), (10.0, 10.0, 10.0), invert=True)
    check_snapshot("clip_group", tree_snapshot(group))
    for obj in clip.clip_objects(s.root):
        clip.remove_clip(obj)
    assert tree_snapshot(group) == empty


def test_plane_orientation_and_validation(blender, tmp_path):
    from mathutils import Vector

    from label_volumes.addon.scene import clip

    s = Scene(blender, tmp_path)
    plane = clip.add_clip_plane(s.root, (1.0, 2.0, 3.0), (0.0, 0.0, -1.0))
    z = plane.matrix_basis.to_3x3() @ Vector((0.0, 0.0, 1.0))
    assert tuple(z) == pytest.approx((0.0, 0.0, -1.0), abs=1e-6)
    assert plane.parent == s.root and tuple(plane.location) == pytest.approx((1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match=r"^clip plane normal must not be zero$"):
        clip.add_clip_plane(s.root, (0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match=r"^clip box needs max > min on every axis, got \(0, 0, 0"):
        clip.add_clip_box(s.root, (0, 0, 0), (1, 0, 1))
    with pytest.raises(ValueError, match=f"^'{s.root.name}' is not a clip object$"):
        clip.remove_clip(s.root)


@pytest.fixture
def registered(blender):
    """The add-on registered (its handlers follow deletions and undo)."""
    import label_volumes

    label_volumes.register()
    yield blender
    label_volumes.unregister()


def delete_like_a_user(bpy, obj) -> None:
    """Delete ``obj`` the way a user does: select it, X in the viewport."""
    view_layer = bpy.context.view_layer
    view_layer.update()
    for other in view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    view_layer.objects.active = obj
    assert bpy.ops.object.delete() == {"FINISHED"}


def test_a_deleted_clip_stops_clipping(registered, tmp_path):
    from label_volumes.addon.scene import clip

    bpy = registered
    s = Scene(bpy, tmp_path)
    s.background((0.0, 0.0, 0.0))
    s.structure("Left", 20, (-20.0, 0.0, 0.0), color_srgb=(1.0, 0.0, 0.0), alpha=1.0)
    s.structure("Right", 20, (20.0, 0.0, 0.0), color_srgb=(0.0, 1.0, 0.0), alpha=1.0)
    red, green = counts(s)
    plane = clip.add_clip_plane(s.root, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    box = clip.add_clip_box(s.root, (-40.0, -40.0, -40.0), (0.0, 40.0, 40.0))
    assert counts(s) == (0, 0)  # the plane keeps +x, the box -x: nothing left

    delete_like_a_user(bpy, plane)  # unlinked from the scene, still in bpy.data
    assert "Clip Plane" in bpy.data.objects
    assert clip.clip_objects(s.root) == [box]
    assert counts(s) == (red, 0)  # only the box cuts now

    bpy.data.objects.remove(box)  # a script deletes the other: the render notices too
    assert clip.clip_objects(s.root) == []
    assert counts(s) == (red, green)

"""Clip objects: planes and boxes that cut every structure of an atlas, evaluated in the shader.

Volumes cannot take a Boolean modifier, so clipping happens in the material: a shared shader
node group (the atlas's *clip group*, "LV Clip Mask") outputs ``Mask`` = 1 where every clip
object keeps the shading point and 0 elsewhere. For each clip object a Texture Coordinate node
with ``.object`` set to the clip gives the point in the clip's local space, so moving, rotating
or scaling a clip changes the render without rebuilding anything. The group is rebuilt only
when clips are added, removed or inverted.

Clip objects are children of the atlas root (location/rotation in atlas millimetres) and carry
the custom properties ``lv_clip_kind`` ("plane" or "box") and ``lv_clip_invert`` (bool):

- plane: a wire mesh square in its local XY plane; keeps the half-space its local +Z points
  into, n . (p - o) >= 0, exactly like a VTK plane (invert keeps the other side);
- box: an Empty drawn as a cube, located at the box centre and scaled by its half-extents, so
  the box is local [-1, 1]^3; keeps the inside (boundary included), invert keeps the outside.

Clip objects are visible in the viewport as wires and never render.

Only clips linked into a scene cut: deleting a clip the usual way (X in the viewport,
``bpy.ops.object.delete()``) unlinks it from the scene but leaves it in ``bpy.data``, still
parented to the root. :func:`sync_clip_group` rebuilds a group whose clips changed that way;
the add-on's handlers (:mod:`..properties.sync`) call it after depsgraph updates, undo,
loading a file and before a render.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from . import nodes as nd
from .objects import link_beside_root

CLIP_KIND_PROP = "lv_clip_kind"
CLIP_INVERT_PROP = "lv_clip_invert"
CLIP_GROUP_PROP = "lv_clip_group"
CLIP_ROOT_PROP = "lv_clip_root"  # on the clip group: the atlas root it belongs to
CLIP_STATE_PROP = "lv_clip_state"  # on the clip group: the clips it was built from
CLIP_GROUP_NAME = "LV Clip Mask"
MASK_SOCKET = "Mask"
KINDS = ("plane", "box")

Vec3 = Sequence[float]


def is_clip(obj: Any) -> bool:
    """Whether ``obj`` is a clip object (has a known ``lv_clip_kind``)."""
    return obj is not None and obj.get(CLIP_KIND_PROP) in KINDS


def in_scene(obj: Any) -> bool:
    """Whether ``obj`` is linked into a scene (False once the user deleted it)."""
    return obj is not None and len(obj.users_scene) > 0


def clip_objects(root: Any) -> list[Any]:
    """The atlas's clips: children of ``root`` marked as clips and linked into a scene, by name."""
    return sorted((c for c in root.children if is_clip(c) and in_scene(c)), key=lambda o: o.name)


def _state(clips: Sequence[Any]) -> str:
    """What a clip group is built from: each clip's name, kind and invert flag."""
    return ";".join(
        f"{c.name}:{c.get(CLIP_KIND_PROP)}:{int(bool(c.get(CLIP_INVERT_PROP, False)))}"
        for c in clips
    )


def group_clips(group: Any) -> list[Any | None]:
    """The objects a clip group tests against (None where one was removed from bpy.data)."""
    return [n.object for n in group.nodes if n.bl_idname == "ShaderNodeTexCoord"]


def group_is_stale(root: Any, group: Any) -> bool:
    """Quick check: a clip the group uses was deleted, unparented, unmarked or edited by hand.

    New clips are not looked for (that needs every object); :func:`sync_clip_group` is the
    full check.
    """
    used = group_clips(group)
    if any(o is None or o.parent != root or not is_clip(o) or not in_scene(o) for o in used):
        return True
    return _state(sorted(used, key=lambda o: o.name)) != group.get(CLIP_STATE_PROP, "")


def sync_clip_group(root: Any) -> bool:
    """Rebuild the atlas's clip group if its clips changed since it was built; True if rebuilt.

    Catches clips deleted (or unlinked) by hand, clips duplicated by hand and invert flags
    edited as custom properties.
    """
    group = root.get(CLIP_GROUP_PROP)
    if group is None:
        return False
    if group.get(CLIP_ROOT_PROP) != root:
        group[CLIP_ROOT_PROP] = root  # files from before the group recorded its root
    if _state(clip_objects(root)) == group.get(CLIP_STATE_PROP, "") and not any(
        o is None for o in group_clips(group)
    ):
        return False
    rebuild_clip_group(root)
    return True


def clip_group(root: Any) -> Any:
    """The atlas's clip node group (created and built on first use, then stored on the root)."""
    import bpy

    group = root.get(CLIP_GROUP_PROP)
    if group is None or group.name not in bpy.data.node_groups:
        group = bpy.data.node_groups.new(CLIP_GROUP_NAME, "ShaderNodeTree")
        root[CLIP_GROUP_PROP] = group
        group[CLIP_ROOT_PROP] = root
        rebuild_clip_group(root)
    return group


def _ensure_interface(group: Any) -> None:
    items = [i for i in group.interface.items_tree if getattr(i, "in_out", None) == "OUTPUT"]
    if not any(i.name == MASK_SOCKET for i in items):
        group.interface.new_socket(MASK_SOCKET, in_out="OUTPUT", socket_type="NodeSocketFloat")


def _add_plane_test(tree: Any, clip: Any, x: float, y: float) -> tuple[Any, str]:
    """Nodes giving 1 where ``clip`` (a plane) cuts the point away: local z < 0."""
    p = clip.name
    coords = nd.add_node(tree, "ShaderNodeTexCoord", f"{p}: Coords", (x, y), object=clip)
    xyz = nd.add_node(tree, "ShaderNodeSeparateXYZ", f"{p}: Local XYZ", (x + 180, y))
    behind = nd.math_node(tree, f"{p}: Behind", "LESS_THAN", (x + 360, y), Value_001=0.0)
    nd.link_all(tree, [(coords, "Object", xyz, 0), (xyz, "Z", behind, 0)])
    return behind, "Value"


def _add_box_test(tree: Any, clip: Any, x: float, y: float) -> tuple[Any, str]:
    """Nodes giving 1 where the point is outside ``clip`` (a box): max |local| > 1."""
    p = clip.name
    coords = nd.add_node(tree, "ShaderNodeTexCoord", f"{p}: Coords", (x, y), object=clip)
    absolute = nd.add_node(
        tree, "ShaderNodeVectorMath", f"{p}: Abs", (x + 180, y), operation="ABSOLUTE"
    )
    xyz = nd.add_node(tree, "ShaderNodeSeparateXYZ", f"{p}: Local XYZ", (x + 360, y))
    max_xy = nd.math_node(tree, f"{p}: Max XY", "MAXIMUM", (x + 540, y))
    max_xyz = nd.math_node(tree, f"{p}: Max XYZ", "MAXIMUM", (x + 720, y))
    outside = nd.math_node(tree, f"{p}: Outside", "GREATER_THAN", (x + 900, y), Value_001=1.0)
    nd.link_all(
        tree,
        [
            (coords, "Object", absolute, 0),
            (absolute, "Vector", xyz, 0),
            (xyz, "X", max_xy, 0),
            (xyz, "Y", max_xy, 1),
            (max_xy, "Value", max_xyz, 0),
            (xyz, "Z", max_xyz, 1),
            (max_xyz, "Value", outside, 0),
        ],
    )
    return outside, "Value"


def rebuild_clip_group(root: Any) -> Any:
    """Rebuild the clip group of ``root`` from its current clip objects; returns the group.

    Mask = product over clips of keep_i, keep_i = 1 - cut_i (or cut_i when inverted), so a
    point is kept only if every clip keeps it; with no clips the mask is 1.
    """
    group = root.get(CLIP_GROUP_PROP)
    if group is None:
        return clip_group(root)  # creates the group, which calls back here
    _ensure_interface(group)
    nd.clear(group)
    out = nd.add_node(group, "NodeGroupOutput", "Group Output", (1400.0, 0.0))
    acc = nd.add_node(group, "ShaderNodeValue", "Keep All", (-400, 200), outputs={0: 1.0})
    acc_socket: str | int = 0
    clips = clip_objects(root)
    group[CLIP_STATE_PROP] = _state(clips)
    for i, clip in enumerate(clips):
        y = -220.0 * i
        builder = _add_plane_test if clip[CLIP_KIND_PROP] == "plane" else _add_box_test
        cut, cut_socket = builder(group, clip, -400.0, y)
        if bool(clip.get(CLIP_INVERT_PROP, False)):
            keep, keep_socket = cut, cut_socket
        else:
            keep = nd.math_node(group, f"{clip.name}: Keep", "SUBTRACT", (600, y), Value=1.0)
            nd.link(group, cut, cut_socket, keep, "Value_001")
            keep_socket = "Value"
        combine = nd.math_node(group, f"{clip.name}: Combine", "MULTIPLY", (800, y))
        nd.link_all(group, [(acc, acc_socket, combine, 0), (keep, keep_socket, combine, 1)])
        acc, acc_socket = combine, "Value"
    nd.link(group, acc, acc_socket, out, MASK_SOCKET)
    return group


def _mark(obj: Any, kind: str, invert: bool) -> None:
    obj[CLIP_KIND_PROP] = kind
    obj[CLIP_INVERT_PROP] = bool(invert)
    obj.hide_render = True
    for attr in ("visible_camera", "visible_diffuse", "visible_glossy", "visible_shadow"):
        setattr(obj, attr, False)


def add_clip_plane(
    root: Any,
    origin_mm: Vec3,
    normal: Vec3,
    name: str = "Clip Plane",
    *,
    invert: bool = False,
    size_mm: float = 100.0,
) -> Any:
    """Add a clip plane through ``origin_mm`` keeping the side ``normal`` points into.

    Keeps points p with n . (p - o) >= 0 (the VTK convention); ``invert`` keeps the other side.
    The plane is a wire square of ``size_mm`` in the object's local XY plane, its local +Z
    along ``normal``; it is shown in the viewport and never rendered.
    """
    import bpy
    from mathutils import Vector

    n = Vector(normal)
    if n.length == 0.0:
        raise ValueError("clip plane normal must not be zero")
    h = 0.5 * float(size_mm)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new(name, mesh)
    obj.display_type = "WIRE"
    obj.show_axis = True  # the local axes show which side (+Z) is kept
    obj.location = Vector(origin_mm)
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = Vector((0.0, 0.0, 1.0)).rotation_difference(n.normalized())
    _mark(obj, "plane", invert)
    link_beside_root(root, obj)
    rebuild_clip_group(root)
    return obj


def add_clip_box(
    root: Any, min_mm: Vec3, max_mm: Vec3, invert: bool = False, name: str = "Clip Box"
) -> Any:
    """Add an axis-aligned clip box from ``min_mm`` to ``max_mm`` (atlas mm).

    Keeps the inside (boundary included); ``invert`` keeps the outside. The box is an Empty
    drawn as a cube at the centre, scaled by the half-extents; rotate/scale it freely.
    """
    import bpy
    from mathutils import Vector

    lo, hi = Vector(min_mm), Vector(max_mm)
    half = (hi - lo) / 2.0
    if min(half) <= 0.0:
        raise ValueError(f"clip box needs max > min on every axis, got {min_mm}, {max_mm}")
    obj = bpy.data.objects.new(name, None)
    obj.empty_display_type = "CUBE"
    obj.empty_display_size = 1.0
    obj.location = (lo + hi) / 2.0
    obj.scale = half
    _mark(obj, "box", invert)
    link_beside_root(root, obj)
    rebuild_clip_group(root)
    return obj


def set_clip_invert(obj: Any, invert: bool) -> None:
    """Flip which side a clip keeps (rebuilds the atlas's clip group)."""
    if not is_clip(obj):
        raise ValueError(f"{obj.name!r} is not a clip object")
    obj[CLIP_INVERT_PROP] = bool(invert)
    if obj.parent is not None:
        rebuild_clip_group(obj.parent)


def remove_clip(obj: Any) -> None:
    """Delete a clip object (and its plane mesh) and rebuild its atlas's clip group."""
    import bpy

    if not is_clip(obj):
        raise ValueError(f"{obj.name!r} is not a clip object")
    root = obj.parent
    data = obj.data
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        bpy.data.meshes.remove(data)
    if root is not None:
        rebuild_clip_group(root)

"""Points as spheres: one mesh object per atlas whose vertices are the points, instanced.

The object (``<atlas> points``) is a child of the atlas root in the atlas collection, its
vertices in atlas mm (scaled to metres by the root, so the camera options' millimetres and the
points' are one frame). Each vertex carries ``lv_color`` (scene-linear), ``lv_color_srgb`` and
``lv_radius`` (mm); a geometry-nodes modifier puts a unit ico sphere on every vertex, scaled by
its radius (*Instance on Points*): Cycles holds one sphere mesh and a transform per point, so
100,000 points stay cheap. Its material (:mod:`.material`) reads the colour from the instance
and is cut by the atlas's clip objects. ``lv_points`` on the object lists the files it draws
(one per line), so that *Load Points* adds to them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ....convert.colors import srgb_to_linear
from ...plan.userdata.points import PointLayer, default_point_radius, point_layer
from .. import nodes as nd
from ..objects import link_beside_root
from .material import COLOR_ATTR, COLOR_SRGB_ATTR, user_data_material

__all__ = ["POINTS_PROP", "draw_points", "load_points", "points_object", "remove_points"]

POINTS_PROP = "lv_points"  # on the points object: the files it draws, one per line
RADIUS_ATTR = "lv_radius"
#: The instanced sphere: an ico sphere of radius 1 subdivided 3 times (320 faces), smooth.
SPHERE_SUBDIVISIONS = 3


def points_object(root: Any) -> Any | None:
    """The atlas's points object (linked into a scene), if any."""
    return next((c for c in root.children if POINTS_PROP in c and c.users_scene), None)


def point_files(root: Any) -> list[Path]:
    """The files the atlas's points object draws (none without one)."""
    obj = points_object(root)
    return [Path(line) for line in str(obj[POINTS_PROP]).splitlines()] if obj else []


def remove_points(root: Any) -> None:
    """Remove the atlas's points object with its mesh and node group."""
    import bpy

    for obj in [c for c in root.children if POINTS_PROP in c]:
        data = obj.data
        groups = [m.node_group for m in obj.modifiers if getattr(m, "node_group", None)]
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0:
            bpy.data.meshes.remove(data)
        for group in groups:
            if group.users == 0:
                bpy.data.node_groups.remove(group)


def _point_mesh(name: str, layer: PointLayer, radius: np.ndarray) -> Any:
    """A mesh of the layer's points (vertices only) with their colour and radius."""
    import bpy

    mesh = bpy.data.meshes.new(name)
    n = len(layer)
    mesh.vertices.add(n)
    mesh.vertices.foreach_set("co", np.ascontiguousarray(layer.xyz, np.float32).ravel())
    srgb = layer.color.astype(np.float64) / 255.0
    for attr, rgb in ((COLOR_ATTR, srgb_to_linear(srgb)), (COLOR_SRGB_ATTR, srgb)):
        rgba = np.ones((n, 4), np.float32)
        rgba[:, :3] = rgb
        mesh.attributes.new(attr, "FLOAT_COLOR", "POINT").data.foreach_set("color", rgba.ravel())
    values = np.ascontiguousarray(radius, np.float32)
    mesh.attributes.new(RADIUS_ATTR, "FLOAT", "POINT").data.foreach_set("value", values)
    mesh.update()
    return mesh


def _instancer(name: str, material: Any) -> Any:
    """The geometry-nodes group putting a sphere of radius ``lv_radius`` in ``material`` on
    every point (instances of a sphere without a material would not take the object's)."""
    import bpy

    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    for io in ("INPUT", "OUTPUT"):
        tree.interface.new_socket("Geometry", in_out=io, socket_type="NodeSocketGeometry")
    add = nd.add_node
    given = add(tree, "NodeGroupInput", "Group Input", (-600, 0))
    sphere = add(tree, "GeometryNodeMeshIcoSphere", "Sphere", (-600, -200),
                 inputs={"Radius": 1.0, "Subdivisions": SPHERE_SUBDIVISIONS})  # fmt: skip
    smooth = add(tree, "GeometryNodeSetShadeSmooth", "Smooth", (-400, -200))
    shaded = add(tree, "GeometryNodeSetMaterial", "Material", (-200, -200),
                 inputs={"Material": material})  # fmt: skip
    radius = add(tree, "GeometryNodeInputNamedAttribute", "Radius", (-200, -400),
                 data_type="FLOAT", inputs={"Name": RADIUS_ATTR})  # fmt: skip
    spheres = add(tree, "GeometryNodeInstanceOnPoints", "Spheres", (0, 0))
    out = add(tree, "NodeGroupOutput", "Group Output", (200, 0))
    nd.link_all(tree, [
        (given, 0, spheres, "Points"),
        (sphere, "Mesh", smooth, "Geometry"),
        (smooth, "Geometry", shaded, "Geometry"), (shaded, "Geometry", spheres, "Instance"),
        (radius, "Attribute", spheres, "Scale"), (spheres, "Instances", out, 0),
    ])  # fmt: skip
    return tree


def draw_points(root: Any, layer: PointLayer, default_radius_mm: float) -> Any:
    """Replace the atlas's points object by one drawing ``layer`` (points without a radius
    of their own get ``default_radius_mm``); returns the object."""
    import bpy

    remove_points(root)
    name = f"{_atlas_name(root)} points"
    material = user_data_material(root, "points")
    mesh = _point_mesh(name, layer, layer.radii(default_radius_mm))
    mesh.materials.append(material)  # found (and removed) with the atlas's objects
    obj = bpy.data.objects.new(name, mesh)
    obj[POINTS_PROP] = "\n".join(str(p) for p in layer.files)
    modifier = obj.modifiers.new("Spheres", "NODES")
    modifier.node_group = _instancer(name, material)
    link_beside_root(root, obj)
    return obj


def _atlas_name(root: Any) -> str:
    linked = list(root.users_collection)
    return linked[0].name if linked else root.name


def load_points(
    root: Any, paths: Sequence[Path], radius_mm: float | None = None
) -> tuple[Any, PointLayer]:
    """Add the points of ``paths`` to those the atlas shows (the panel's *Load Points*): the
    files read and checked (InputError, one line: nothing changes then), every group of them
    coloured anew from the palette; ``radius_mm`` None: the atlas's default radius."""
    from ..atlas import atlas_from_root

    files = list(dict.fromkeys([*point_files(root), *(Path(p) for p in paths)]))
    layer = point_layer(files)
    if radius_mm is None:
        radius_mm = default_point_radius(*atlas_from_root(root).bounds_mm())
    return draw_points(root, layer, radius_mm), layer

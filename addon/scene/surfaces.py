"""Surfaces: a mesh object per structure beside its volume, shown as ``volume``, ``surface`` or
``both``.

What a structure shows is a custom property of its *volume object* (the structure's one source
of truth): ``lv_display`` (``volume`` by default) and ``lv_surface_alpha`` (the surface's
opacity, 1 by default). Its surface is a mesh object named ``<structure> surface``, a child of
the atlas root in the atlas collection (vertices in atlas mm, scaled to metres by the root like
the volumes), with ``lv_label``, ``lv_surface`` and the look properties the shared surface
material reads (:mod:`.surface_material`) copied from the volume object by :func:`follow`.

Meshes are read from the atlas folder (:mod:`.mesh_files`, made on demand where it has none)
only when some structure is shown as ``surface`` or ``both``: :func:`ensure_surfaces`.
Visibility: a structure's ``visible`` hides or shows whichever of its two objects its display
mode uses (:func:`show`); :func:`structure_visible` reads it back from them.

Neighbours' meshes share their interface exactly (two coincident triangles per shared face, one
of each mesh), which Cycles cannot order: a ray through a translucent interface finds both at
the same distance and, where the two distances agree to the last bit (most faces seen along a
standard view), skips the second one: speckle; opaque faces fight. So each Blender mesh is
moved in along its vertex normals by :data:`INSET_VOXELS` of a voxel (:func:`mesh_data`): the
two faces of an interface then lie that far either side of it, each structure's own face on its
side, in the same order for every ray. The mesh files stay as they are.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ...convert.progress import Say, say_nothing
from ..plan import looks
from ..plan.looks import (
    DEFAULT_DISPLAY,
    DEFAULT_SURFACE_ALPHA,
    DISPLAY_MODES,
    check_display,
    check_surface_alpha,
)
from . import volume_material as materials
from .surface_material import SURFACE_ALPHA_PROP, follow_volume_look, surface_material

DISPLAY_PROP = "lv_display"
VISIBLE_PROP = "lv_visible"  # the wish, where the surface that would show it is not made yet
SURFACE_OBJECT_PROP = "lv_surface_object"  # on the volume object: its surface object
SURFACE_PROP = "lv_surface"  # on a surface object: True
#: Transparent bounces a render with surfaces needs at least (each culled back face is one).
MIN_TRANSPARENT_BOUNCES = 64
#: How far each structure's surface is moved in along its vertex normals, in voxels (of the
#: atlas's smallest spacing): 0.02 voxel is far below a pixel, and the 0.04 voxel between the
#: two faces of an interface is hundreds of float steps of a camera distance of ten atlases.
INSET_VOXELS = 0.02

_MIRRORED = (materials.COLOR_PROP, materials.COLOR_SRGB_PROP, materials.CLIPPED_PROP)


def display_of(obj: Any) -> str:
    """What the structure of volume object ``obj`` shows: volume, surface or both."""
    mode = str(obj.get(DISPLAY_PROP, DEFAULT_DISPLAY))
    return mode if mode in DISPLAY_MODES else DEFAULT_DISPLAY


def surface_alpha_of(obj: Any) -> float:
    """The structure's surface opacity (0..1)."""
    return float(obj.get(SURFACE_ALPHA_PROP, DEFAULT_SURFACE_ALPHA))


def surface_object(obj: Any) -> Any | None:
    """The surface mesh object of the structure of volume object ``obj``, if made."""
    surface = obj.get(SURFACE_OBJECT_PROP)
    if surface is None or surface.get(SURFACE_PROP) is None or not surface.users_scene:
        return None
    return surface


def wants_surface(obj: Any) -> bool:
    """Whether the structure is shown (or to be shown) as a surface."""
    return display_of(obj) != "volume"


def structure_visible(obj: Any) -> bool:
    """Whether the structure is visible: from the object its display mode shows."""
    if display_of(obj) != "surface":
        return not obj.hide_render
    surface = surface_object(obj)
    if surface is None:
        return bool(obj.get(VISIBLE_PROP, True))
    return not surface.hide_render


def show(obj: Any, visible: bool) -> None:
    """Show or hide the structure: its volume where its mode has one, its surface likewise."""
    mode = display_of(obj)
    obj[VISIBLE_PROP] = bool(visible)
    hide_volume = not (visible and mode != "surface")
    if obj.hide_render != hide_volume or obj.hide_viewport != hide_volume:
        obj.hide_render = obj.hide_viewport = hide_volume
    surface = surface_object(obj)
    if surface is not None:
        hide = not (visible and mode != "volume")
        if surface.hide_render != hide or surface.hide_viewport != hide:
            surface.hide_render = surface.hide_viewport = hide


def set_surface_look(
    obj: Any, *, display: str | None = None, surface_alpha: float | None = None
) -> None:
    """Set what the structure of volume object ``obj`` shows and its surface opacity (no
    rebuild: properties the material reads and the two objects' visibility)."""
    visible = structure_visible(obj)
    if display is not None:
        obj[DISPLAY_PROP] = check_display(display)
    if surface_alpha is not None:
        obj[SURFACE_ALPHA_PROP] = check_surface_alpha(surface_alpha)
    show(obj, visible)
    follow(obj)


def follow(obj: Any) -> None:
    """Copy the structure's colour, clipping and surface opacity to its surface object."""
    surface = surface_object(obj)
    if surface is None:
        return
    for key in _MIRRORED:
        if key in obj and (key not in surface or list(_seq(surface[key])) != list(_seq(obj[key]))):
            surface[key] = obj[key]
    alpha = surface_alpha_of(obj)
    if surface.get(SURFACE_ALPHA_PROP) != alpha:
        surface[SURFACE_ALPHA_PROP] = alpha
    srgb = tuple(obj.get(materials.COLOR_SRGB_PROP, looks.DEFAULT_COLOR_SRGB))
    surface.color = (*srgb, 1.0)  # the Solid viewport's object colour
    surface.update_tag()


def _seq(value: Any) -> Any:
    try:
        return [float(v) for v in value]
    except TypeError:
        return [value]


# --- mesh objects ---------------------------------------------------------------------------


def mesh_data(name: str, mesh: Any, inset_mm: float = 0.0) -> Any:
    """A Blender mesh (smooth shaded) from a :class:`~..convert.mesh.extract.Mesh` in mm, every
    vertex moved ``inset_mm`` against its (outward) vertex normal."""
    import bpy
    import numpy as np

    data = bpy.data.meshes.new(name)
    nv, nt = len(mesh.vertices), len(mesh.triangles)
    co = np.ascontiguousarray(mesh.vertices, np.float32).ravel()
    data.vertices.add(nv)
    data.vertices.foreach_set("co", co)
    data.loops.add(3 * nt)
    data.loops.foreach_set("vertex_index", np.ascontiguousarray(mesh.triangles, np.int32).ravel())
    data.polygons.add(nt)
    data.polygons.foreach_set("loop_start", np.arange(0, 3 * nt, 3, dtype=np.int32))
    data.update(calc_edges=True)
    if inset_mm > 0.0 and nv:
        normals = np.empty(3 * nv, np.float32)
        data.vertex_normals.foreach_get("vector", normals)  # unit, outward (zero where none)
        data.vertices.foreach_set("co", co - np.float32(inset_mm) * normals)
        data.update()
    data.shade_smooth()
    return data


def inset_mm(root: Any) -> float:
    """How far the atlas's surfaces are moved in (mm): :data:`INSET_VOXELS` of its smallest
    voxel spacing (from its manifest)."""
    from ...convert.manifest import read_manifest
    from .objects import atlas_folder

    return INSET_VOXELS * min(float(v) for v in read_manifest(atlas_folder(root)).spacing)


def _surface_object(vol: Any, mesh: Any, root: Any, material: Any, inset: float) -> Any:
    import bpy

    from .objects import LABEL_PROP, NAME_PROP, link_beside_root

    name = str(vol.get(NAME_PROP, vol.name))
    data = mesh_data(f"{name} surface", mesh, inset)
    data.materials.append(material)
    obj = bpy.data.objects.new(f"{name} surface", data)
    obj[LABEL_PROP] = vol[LABEL_PROP]
    obj[NAME_PROP] = name
    obj[SURFACE_PROP] = True
    link_beside_root(root, obj)
    vol[SURFACE_OBJECT_PROP] = obj
    return obj


def ensure_surfaces(
    root: Any, labels: Iterable[int] | None = None, say: Say = say_nothing
) -> list[Any]:
    """Make the surface objects of the structures shown as surface or both (or of ``labels``)
    that have none yet, reading (or first making) the atlas's meshes; returns those made.

    Nothing is read where every such structure has its surface already.
    """
    from .mesh_files import read_meshes
    from .objects import LABEL_PROP, NAME_PROP, atlas_folder, structure_objects

    objects = structure_objects(root)
    chosen = set(objects) if labels is None else {int(v) for v in labels}
    missing = [
        obj
        for label, obj in objects.items()
        if label in chosen and (labels is not None or wants_surface(obj))
        and surface_object(obj) is None
    ]  # fmt: skip
    if not missing:
        follow_volume_look(root)
        return []
    visible = {o.name: structure_visible(o) for o in missing}
    names = {int(o[LABEL_PROP]): str(o.get(NAME_PROP, o.name)) for o in missing}
    meshes = read_meshes(atlas_folder(root), list(names), names, say)
    material = surface_material(root)
    inset = inset_mm(root)
    made = []
    for obj in missing:
        mesh = meshes.get(int(obj[LABEL_PROP]))
        if mesh is None:
            continue
        made.append(_surface_object(obj, mesh, root, material, inset))
        show(obj, visible[obj.name])
        follow(obj)
    return made


def structure_labels(root: Any) -> list[int]:
    """The labels of the atlas's structures (volume objects linked into a scene)."""
    from .objects import structure_objects

    return list(structure_objects(root))


def surface_objects(root: Any) -> dict[int, Any]:
    """The atlas's surface objects by label (linked into a scene)."""
    from .objects import LABEL_PROP

    return {
        int(c[LABEL_PROP]): c
        for c in root.children
        if c.get(SURFACE_PROP) is not None and LABEL_PROP in c and c.users_scene
    }


def prepare_scene(scene: Any, root: Any) -> None:
    """Before a render: the surface material follows the volume look, and Cycles gets enough
    transparent bounces for translucent surfaces (each culled back face takes one), none of
    them ended by Russian roulette; where the atlas has clips, as many transmission bounces
    (each cut-away face a ray passes takes one, see :mod:`.surface_material`), also without
    roulette, and a transparent film that lets them through."""
    from .clip import clip_objects

    follow_volume_look(root)
    shown = [o for o in surface_objects(root).values() if not o.hide_render]
    if not shown:
        return
    cycles = scene.cycles
    if cycles.transparent_max_bounces < MIN_TRANSPARENT_BOUNCES:
        cycles.transparent_max_bounces = MIN_TRANSPARENT_BOUNCES
    if cycles.min_transparent_bounces < cycles.transparent_max_bounces:
        # no Russian roulette on transparent bounces: it speckles layered translucent
        # surfaces (cortex parcels: a ray crosses tens of faces) and a crossing costs little
        cycles.min_transparent_bounces = cycles.transparent_max_bounces
    if not clip_objects(root):
        return
    for key in ("transmission_bounces", "max_bounces", "min_light_bounces"):
        if getattr(cycles, key) < MIN_TRANSPARENT_BOUNCES:
            setattr(cycles, key, MIN_TRANSPARENT_BOUNCES)
    if not cycles.film_transparent_glass:
        cycles.film_transparent_glass = True  # cut-away faces stay see-through on the film

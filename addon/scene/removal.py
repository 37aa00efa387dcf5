"""Removing an atlas from Blender's data with nothing of it left behind.

An atlas is more than its collection: structures or clips deleted by hand are unlinked from
every scene but stay in ``bpy.data`` (the structure list and the clip group still point at
them), its root may have been deleted the same way, and its surfaces, clip planes, combined
volume, materials and clip node group are datablocks of their own. Root and structures
reference each other, so orphan purge cannot free any of it: :func:`remove_atlas_data` removes
it all. The atlas's objects are those of its collection and the root's descendants the add-on
marked (an ``lv_`` custom property: structure, surface, clip, combined volume, points,
neuron); an object of the user's own parented to the root stays, where in the world it was.
Plain ``bpy.data``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .clip import CLIP_GROUP_PROP, CLIP_ROOT_PROP
from .objects import ATLAS_PROP, LABEL_PROP, find_atlas_collection
from .surface_material import MATERIAL_PROP

__all__ = ["atlas_parts", "remove_atlas_data"]


MARK_PREFIX = "lv_"  # the custom properties that mark the add-on's objects


def _is_root(obj: Any) -> bool:
    return obj.type == "EMPTY" and ATLAS_PROP in obj


def _is_marked(obj: Any) -> bool:
    """An object the add-on made for an atlas (root, structure, surface, clip, combined)."""
    return any(key.startswith(MARK_PREFIX) for key in obj.keys())  # noqa: SIM118 (an ID)


def atlas_parts(atlas: str | os.PathLike[str] | Any) -> tuple[list[Any], Any | None]:
    """The root empties and the collection of an atlas given by its folder or its root.

    By folder: every root loaded from it (deleted by hand or not). By root: that root, and
    its collection (the one it is linked into, else the one recorded for its folder).
    """
    import bpy

    if isinstance(atlas, bpy.types.Object):
        linked = [c for c in atlas.users_collection if ATLAS_PROP in c]
        folder = atlas.get(ATLAS_PROP)
        found = find_atlas_collection(folder) if folder and not linked else None
        return [atlas], linked[0] if linked else found
    key = str(Path(atlas).resolve())
    roots = [o for o in bpy.data.objects if ATLAS_PROP in o and _is_root(o)
             and o.get(ATLAS_PROP) == key]  # fmt: skip
    return roots, find_atlas_collection(key)


def _owned(roots: list[Any], collection: Any | None) -> tuple[list[Any], list[Any]]:
    """(the atlas's objects, the user's own objects parented to its roots)."""
    ours: dict[int, Any] = {o.as_pointer(): o for o in roots}
    if collection is not None:
        ours.update((o.as_pointer(), o) for o in collection.all_objects)
    theirs: dict[int, Any] = {}
    for root in roots:
        for obj in root.children_recursive:
            if obj.as_pointer() not in ours:
                (ours if _is_marked(obj) else theirs)[obj.as_pointer()] = obj
    return list(ours.values()), list(theirs.values())


def _keep_in_place(theirs: list[Any], roots: list[Any]) -> None:
    """The user's objects parented to a root lose the parent, not their place in the world."""
    for obj in theirs:
        if obj.parent in roots:
            world = obj.matrix_world.copy()
            obj.parent = None
            obj.matrix_world = world


def _datablocks(ours: list[Any], roots: list[Any]) -> tuple[set[Any], set[Any], set[Any]]:
    """(object data, materials, node groups) the atlas's objects use or its roots record."""
    import bpy

    data, mats, groups = set(), set(), set()
    for obj in ours:
        if obj.data is not None:
            data.add(obj.data)
            mats.update(m for m in getattr(obj.data, "materials", ()) if m is not None)
    for root in roots:
        mats.update(m for m in (root.get(MATERIAL_PROP),) if m is not None)
        groups.update(g for g in (root.get(CLIP_GROUP_PROP),) if g is not None)
        groups.update(g for g in bpy.data.node_groups if g.get(CLIP_ROOT_PROP) == root)
    for material in mats:
        tree = material.node_tree
        nodes = tree.nodes if tree is not None else ()
        groups.update(n.node_tree for n in nodes if getattr(n, "node_tree", None) is not None)
    return data, mats, groups


def remove_atlas_data(atlas: str | os.PathLike[str] | Any) -> int:
    """Remove the atlas given by its folder or root empty, and every datablock of it: root,
    structure volumes and their volumes, surfaces and their meshes, clip planes and boxes
    (those deleted by hand included), its combined volume, its materials and clip node group
    (where nothing else uses them), and its collection. Returns how many structures went."""
    import bpy

    roots, collection = atlas_parts(atlas)
    ours, theirs = _owned(roots, collection)
    if not ours and collection is None:
        return 0
    _keep_in_place(theirs, roots)
    data, mats, groups = _datablocks(ours, roots)
    structures = sum(1 for o in ours if o.type == "VOLUME" and LABEL_PROP in o)
    modifier_groups = {m.node_group for o in ours for m in o.modifiers
                       if getattr(m, "node_group", None) is not None}  # fmt: skip
    for obj in ours:
        bpy.data.objects.remove(obj)
    for group in modifier_groups:  # geometry nodes (points' spheres): before their materials
        if group.users == 0:
            bpy.data.node_groups.remove(group)
    for block in data:
        if block.users == 0:
            bpy.data.batch_remove([block])
    for material in mats:
        if material.users == 0:
            bpy.data.materials.remove(material)
    for group in groups:
        if group.users == 0:
            bpy.data.node_groups.remove(group)
    if collection is not None:
        bpy.data.collections.remove(collection)
    return structures

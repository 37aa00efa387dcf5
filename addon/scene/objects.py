"""An atlas's objects in Blender's data: the custom properties that mark them, and finding the
structures, material, folder and grid files of an atlas root (no loading: :mod:`.atlas`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ...convert.errors import InputError
from ...convert.manifest import STRUCTURES_DIR, is_atlas_folder, read_manifest

MM_TO_M = 0.001  # atlas files are in millimetres; Blender scenes in metres
ATLAS_PROP = "lv_atlas"  # on the root empty and the collection: the atlas folder
HEMISPHERE_PROP = "lv_hemisphere"  # on the root: "left" or "right" renders only that side
LABEL_PROP = "lv_label"  # on every structure object: its label value
SOURCE_PROP = "lv_source"  # on the root and the collection: the label field it was imported from
NAME_PROP = "lv_name"  # the structure's name as the colour table writes it


def world_matrix(obj: Any) -> Any:
    """``obj``'s world matrix from its own and its parents' transforms.

    Unlike ``matrix_world`` this is right before the depsgraph has been evaluated (for example
    just after an object was created or moved from a script).
    """
    m = obj.matrix_basis.copy()
    while obj.parent is not None:
        m = obj.parent.matrix_basis @ obj.matrix_parent_inverse @ m
        obj = obj.parent
    return m


def label_value(label: int) -> int | float:
    """A label as a custom property holds it: Blender's integer properties are 32-bit signed,
    so labels above 2**31 - 1 (up to 2**32 - 1) are stored as exact floats; ``int()`` reads
    either back."""
    return int(label) if int(label) < 2**31 else float(label)


def objects_in_scenes() -> set[int]:
    """The objects linked into any scene (as pointers): one pass over the scenes."""
    import bpy

    return {o.as_pointer() for scene in bpy.data.scenes for o in scene.objects}


def structure_objects(root: Any, *, deleted: bool = False) -> dict[int, Any]:
    """The atlas's structure objects by label (children of the root with a label).

    Objects the user deleted by hand (unlinked from every scene but still in ``bpy.data``) are
    left out unless ``deleted``.
    """
    objects = {
        int(c[LABEL_PROP]): c for c in root.children if LABEL_PROP in c and c.type == "VOLUME"
    }
    if deleted:
        return objects
    linked = objects_in_scenes()
    return {label: o for label, o in objects.items() if o.as_pointer() in linked}


def _grid_file(volume: Any) -> Path:
    import bpy

    return Path(bpy.path.abspath(volume.filepath, library=volume.library))


def resolve_grid_paths(root: Any) -> int:
    """Make every structure volume of ``root`` find its grid file; returns how many were fixed.

    A volume whose file does not resolve (a .blend copied to another folder: its paths are
    relative to the .blend) is re-pointed at the same structure in the atlas folder recorded
    on the root, when that folder still exists. Raises InputError naming the atlas where grid
    files stay missing: the render would otherwise come out blank.
    """
    missing = [
        o for o in structure_objects(root).values()
        if o.data.library is None and not _grid_file(o.data).is_file()
    ]  # fmt: skip
    if not missing:
        return 0
    recorded = Path(str(root.get(ATLAS_PROP, "")))
    fixed = 0
    if str(recorded) and is_atlas_folder(recorded):
        files = {s.label: s.file for s in read_manifest(recorded).structures}
        for obj in missing:
            rel = files.get(int(obj[LABEL_PROP]))
            if rel is not None and (recorded / rel).is_file():
                obj.data.filepath = str(recorded / rel)
                fixed += 1
    still = [o for o in missing if not _grid_file(o.data).is_file()]
    if still:
        raise InputError(
            f"{len(still)} of the grid files of atlas {root.name!r} are missing (for example "
            f"{_grid_file(still[0].data)}) and its atlas folder {recorded} is gone: copy the "
            "atlas folder along with the .blend, or import the label field again"
        )
    return fixed


def atlas_material_of(root: Any) -> Any | None:
    """The atlas's shared transfer-function material (from its structure objects)."""
    for obj in structure_objects(root).values():
        mats = obj.data.materials
        if len(mats) and mats[0] is not None:
            return mats[0]
    return None


def atlas_folder(root: Any) -> Path:
    """The converted folder of the atlas of ``root``.

    The root records it as an absolute path; where that folder is gone (the project moved),
    the folder is found from a structure volume's (possibly relative) file path.
    """
    import bpy

    recorded = Path(str(root.get(ATLAS_PROP, "")))
    if str(recorded) and is_atlas_folder(recorded):
        return recorded
    for obj in structure_objects(root).values():
        path = Path(bpy.path.abspath(obj.data.filepath, library=obj.data.library))
        if path.parent.name == STRUCTURES_DIR and is_atlas_folder(path.parent.parent):
            return path.parent.parent.resolve()
    return recorded


def find_atlas_collection(folder: str | os.PathLike[str]) -> Any | None:
    """The collection of the atlas loaded from ``folder``, if any."""
    import bpy

    key = str(Path(folder).resolve())
    for collection in bpy.data.collections:
        if collection.get(ATLAS_PROP) == key:
            return collection
    return None


def link_beside_root(root: Any, obj: Any) -> None:
    """Put ``obj`` in the atlas's collection (the first the root is in; the first scene's
    where it is in none) as a child of ``root``."""
    import bpy

    collections = list(root.users_collection) or [bpy.data.scenes[0].collection]
    collections[0].objects.link(obj)
    obj.parent = root


def atlas_roots(scene: Any) -> list[Any]:
    """The atlas roots in ``scene``."""
    return [o for o in scene.objects if o.type == "EMPTY" and ATLAS_PROP in o]


def resolve_scene_grid_paths(scene: Any) -> int:
    """:func:`resolve_grid_paths` for every atlas in ``scene``; returns how many were fixed."""
    return sum(resolve_grid_paths(root) for root in atlas_roots(scene))


def atlases_from_source(source: str | os.PathLike[str], scene: Any) -> list[Any]:
    """The atlas collections in ``scene`` imported from the label field ``source``."""
    key = str(Path(source).resolve())
    return [c for c in scene.collection.children_recursive if c.get(SOURCE_PROP) == key]


def time_point(scene: Any, volume: Any) -> int | None:
    """The time point a structure's volume shows at ``scene``'s frame (None: no series)."""
    if not volume.is_sequence:
        return None
    t = scene.frame_current - volume.frame_start + 1 + volume.frame_offset
    return max(0, min(int(volume.frame_duration) - 1, int(t)))

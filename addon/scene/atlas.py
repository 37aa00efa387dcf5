"""Load a converted atlas (or a label field, converted into a cache) into Blender's data.

One collection per atlas holds an "atlas root" empty scaling millimetres to metres and one
Volume object per structure parented to it, all sharing the atlas's transfer-function material
(see :mod:`.materials`). Plain functions on ``bpy.data``; usable from scripts and operators.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# The render cache is bpy-free (convert/cache.py); its functions are re-exported here.
from ...convert.cache import cache_folder, cache_root, cached_conversion  # noqa: F401
from ...convert.errors import InputError
from ...convert.manifest import STRUCTURES_DIR, Manifest, is_atlas_folder, read_manifest
from . import volume_material as materials
from .clip import CLIP_GROUP_PROP

MM_TO_M = 0.001  # atlas files are in millimetres; Blender scenes in metres
ATLAS_PROP = "lv_atlas"  # on the root empty and the collection: the atlas folder
LABEL_PROP = "lv_label"  # on every structure object: its label value
SOURCE_PROP = "lv_source"  # on the root and the collection: the label field it was imported from
NAME_PROP = "lv_name"  # the structure's name as the colour table writes it


@dataclass
class Atlas:
    """A loaded atlas: its root empty, collection, shared material and structure objects."""

    name: str
    folder: Path
    manifest: Manifest
    collection: Any
    root: Any
    material: Any
    structures: dict[int, Any]

    @property
    def atlas_to_world(self) -> Any:
        """The root's world matrix: atlas millimetres to Blender world metres."""
        return world_matrix(self.root)

    def bounds_mm(self) -> tuple[list[float], list[float]]:
        """The box around every structure's voxel centres, in atlas mm."""
        lows = [s.bbox_world[0] for s in self.manifest.structures]
        highs = [s.bbox_world[1] for s in self.manifest.structures]
        return [min(v[a] for v in lows) for a in range(3)], [
            max(v[a] for v in highs) for a in range(3)
        ]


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


def stem(path: Path) -> str:
    """A label field's name without its (possibly double) extension, from the readers' table."""
    from ...convert.readers import stem as field_stem

    return field_stem(path)


def load(
    source: str | os.PathLike[str], colors: str | os.PathLike[str] | None = None, **kwargs: Any
) -> Atlas:
    """Load a converted folder, or a label field (a file, or a BrainGlobe or OME-Zarr folder:
    converted into the cache first)."""
    source = Path(source)
    if is_atlas_folder(source):
        return load_atlas(source, **kwargs)
    smooth = kwargs.pop("smooth", None)
    folder = cached_conversion(source, Path(colors) if colors else None, smooth)
    kwargs.setdefault("name", stem(source))
    kwargs.setdefault("source", source)
    return load_atlas(folder, **kwargs)


def load_atlas(
    folder: str | os.PathLike[str],
    *,
    scene: Any | None = None,
    name: str | None = None,
    alpha: float = materials.DEFAULT_ALPHA,
    unit_distance_mm: float = materials.DEFAULT_UNIT_DISTANCE_MM,
    shading: str = "emission",
    source: str | os.PathLike[str] | None = None,
) -> Atlas:
    """Build the atlas of a converted folder in ``scene`` (default: the first scene).

    Loading the same folder again replaces the earlier atlas; so does importing the same label
    field ``source`` into the same scene again, with other options (another smoothing or colour
    table: another cache folder). Raises InputError where the folder is not a converted atlas or
    a grid file cannot be loaded; nothing is left half-built.
    """
    import bpy

    folder = Path(folder).resolve()
    manifest = read_manifest(folder)
    scene = scene or bpy.data.scenes[0]
    name = name or folder.name
    remove_atlas(folder)
    source_key = str(Path(source).resolve()) if source is not None else None
    if source_key is not None:
        for old in atlases_from_source(source_key, scene):
            remove_atlas(old[ATLAS_PROP])

    collection = bpy.data.collections.new(name)
    collection[ATLAS_PROP] = str(folder)
    if source_key is not None:
        collection[SOURCE_PROP] = source_key
    scene.collection.children.link(collection)
    root = bpy.data.objects.new(f"{name} root", None)
    root.empty_display_type = "PLAIN_AXES"
    root.empty_display_size = 10.0
    root.scale = (MM_TO_M,) * 3
    root[ATLAS_PROP] = str(folder)
    if source_key is not None:
        root[SOURCE_PROP] = source_key
    collection.objects.link(root)
    try:
        material = materials.atlas_material(f"{name} transfer function", root)
        materials.set_shading(material, shading)
        structures = {}
        for s in manifest.structures:
            obj = _structure_object(s, folder, collection, root, material)
            materials.set_structure_look(
                obj, color_srgb=s.color, alpha=alpha, unit_distance_mm=unit_distance_mm
            )
            structures[s.label] = obj
    except BaseException:
        remove_atlas(folder)
        raise
    return Atlas(name, folder, manifest, collection, root, material, structures)


def _structure_object(s: Any, folder: Path, collection: Any, root: Any, material: Any) -> Any:
    import bpy

    volume = bpy.data.volumes.new(s.name)
    volume.filepath = str(folder / s.file)
    volume.grids.load()
    if not volume.grids.is_loaded:
        message = volume.grids.error_message or "unknown error"
        bpy.data.volumes.remove(volume)
        raise InputError(f"cannot load {folder / s.file}: {message}")
    volume.render.space = "OBJECT"
    obj = bpy.data.objects.new(s.name, volume)
    obj[LABEL_PROP] = label_value(s.label)
    obj[NAME_PROP] = s.name
    obj.parent = root
    collection.objects.link(obj)
    materials.assign_material(obj, material)
    return obj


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


def atlas_from_root(root: Any) -> Atlas:
    """An :class:`Atlas` for an atlas already in the file (reads its manifest).

    Raises InputError where the atlas folder is gone.
    """
    folder = atlas_folder(root)
    manifest = read_manifest(folder)
    collection = root.users_collection[0] if root.users_collection else None
    name = collection.name if collection is not None else root.name
    return Atlas(
        name, folder, manifest, collection, root, atlas_material_of(root), structure_objects(root)
    )


def find_atlas_collection(folder: str | os.PathLike[str]) -> Any | None:
    """The collection of the atlas loaded from ``folder``, if any."""
    import bpy

    key = str(Path(folder).resolve())
    for collection in bpy.data.collections:
        if collection.get(ATLAS_PROP) == key:
            return collection
    return None


def resolve_scene_grid_paths(scene: Any) -> int:
    """:func:`resolve_grid_paths` for every atlas in ``scene``; returns how many were fixed."""
    roots = [o for o in scene.objects if o.type == "EMPTY" and ATLAS_PROP in o]
    return sum(resolve_grid_paths(root) for root in roots)


def atlases_from_source(source: str | os.PathLike[str], scene: Any) -> list[Any]:
    """The atlas collections in ``scene`` imported from the label field ``source``."""
    key = str(Path(source).resolve())
    return [c for c in scene.collection.children_recursive if c.get(SOURCE_PROP) == key]


def remove_atlas(folder: str | os.PathLike[str]) -> None:
    """Remove the atlas loaded from ``folder``: its objects, volumes, material and collection."""
    import bpy

    collection = find_atlas_collection(folder)
    if collection is None:
        return
    used_materials = set()
    groups = {obj.get(CLIP_GROUP_PROP) for obj in collection.all_objects} - {None}
    for obj in list(collection.all_objects):
        data = obj.data
        if data is not None and hasattr(data, "materials"):
            used_materials.update(m for m in data.materials if m is not None)
        bpy.data.objects.remove(obj)
        if isinstance(data, bpy.types.Volume) and data.users == 0:
            bpy.data.volumes.remove(data)
        elif isinstance(data, bpy.types.Mesh) and data.users == 0:
            bpy.data.meshes.remove(data)
    for material in used_materials:
        if material.users == 0:
            bpy.data.materials.remove(material)
    for group in groups:
        if group.users == 0:
            bpy.data.node_groups.remove(group)
    bpy.data.collections.remove(collection)


def structures_matching(atlas: Atlas, selector: str) -> list[Any]:
    """Structure objects selected by a label (``17``), a name or a glob of names (``left_*``),
    an acronym (``VISp``), or a structure or group and everything below it in the atlas's
    hierarchy (``Isocortex/**``, by acronym or name)."""
    from fnmatch import fnmatchcase

    from ...convert.hierarchy import structures_selected

    selector = selector.strip()
    below = structures_selected(atlas.manifest, selector)
    if below is not None:
        return [atlas.structures[v] for v in below if v in atlas.structures]
    if selector.isdigit():
        obj = atlas.structures.get(int(selector))
        return [obj] if obj is not None else []
    pattern = selector.lower()
    acronyms = {s.label: (s.acronym or "").lower() for s in atlas.manifest.structures}
    return [
        obj
        for label, obj in atlas.structures.items()
        if fnmatchcase(str(obj.get(NAME_PROP, obj.name)).lower(), pattern)
        or (acronyms.get(label) and fnmatchcase(acronyms[label], pattern))
    ]

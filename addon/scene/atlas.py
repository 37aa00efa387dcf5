"""Load a converted atlas (or a label field, converted into a cache) into Blender's data.

One collection per atlas holds an "atlas root" empty scaling millimetres to metres and one
Volume object per structure parented to it, all sharing the atlas's transfer-function material
(see :mod:`.volume_material`). Plain functions on ``bpy.data``; usable from scripts and operators.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...convert.cache import cached_conversion
from ...convert.errors import InputError
from ...convert.manifest import Manifest, check_grid_files, is_atlas_folder, read_manifest
from ..plan import looks
from . import volume_material as materials
from .look import set_structure_look
from .objects import (
    ATLAS_PROP,
    LABEL_PROP,
    MM_TO_M,
    NAME_PROP,
    SOURCE_PROP,
    atlas_folder,
    atlas_material_of,
    atlases_from_source,
    label_value,
    structure_objects,
    world_matrix,
)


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
    alpha: float = looks.DEFAULT_ALPHA,
    unit_distance_mm: float | None = None,
    shading: str = "emission",
    source: str | os.PathLike[str] | None = None,
) -> Atlas:
    """Build the atlas of a converted folder in ``scene`` (default: the first scene).

    ``alpha`` is the opacity per ``unit_distance_mm``, by default the atlas's own unit
    distance (one voxel's edge, recorded in its manifest). Loading the same folder again
    replaces the earlier atlas; so does importing the same label field ``source`` into the
    same scene again, with other options (another smoothing or colour table: another cache
    folder). Raises InputError where the folder is not a converted atlas or
    a grid file cannot be loaded; nothing is left half-built.
    """
    import bpy

    folder = Path(folder).resolve()
    manifest = read_manifest(folder)
    check_grid_files(folder, manifest)  # a damaged file refused before Blender reads it
    if unit_distance_mm is None:
        unit_distance_mm = manifest.unit_distance_mm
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
        length = len(getattr(manifest, "time_points", None) or [])
        for s in manifest.structures:
            obj = _structure_object(s, folder, collection, root, material, length)
            set_structure_look(
                obj, color_srgb=s.color, alpha=alpha, unit_distance_mm=unit_distance_mm
            )
            structures[s.label] = obj
    except BaseException:
        remove_atlas(folder)
        raise
    return Atlas(name, folder, manifest, collection, root, material, structures)


def _structure_object(
    s: Any, folder: Path, collection: Any, root: Any, material: Any, series: int = 0
) -> Any:
    """The structure's volume object; of a series (``series`` time points), a volume
    sequence whose time point ``t`` shows at the scene's frame ``1 + t``."""
    import bpy

    volume = bpy.data.volumes.new(s.name)
    volume.filepath = str(folder / s.file)
    if series:
        volume.is_sequence = True
        # frame f reads file f - start + 1 + offset (measured): time point t at frame 1 + t
        volume.frame_start, volume.frame_duration, volume.frame_offset = 1, series, -1
        volume.sequence_mode = "EXTEND"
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


def remove_atlas(atlas: str | os.PathLike[str] | Any) -> int:
    """Remove the atlas loaded from a folder, or of a root empty, with every datablock of it:
    its root, objects (those deleted by hand too), volumes, surfaces, clips, materials, clip
    node group and collection (:func:`.removal.remove_atlas_data`). Returns how many
    structures were removed (0: no such atlas)."""
    from .removal import remove_atlas_data

    return remove_atlas_data(atlas)


def structures_matching(atlas: Atlas, selector: str) -> list[Any]:
    """Structure objects selected by a label (``17``), a name or a glob of names (``left_*``),
    an acronym (``VISp``), a group and everything below it (``grey``, the same as
    ``grey/**``), a structure or group and everything below it (``Isocortex/**``) or its
    direct children (``Isocortex/*``), by acronym or name: see
    :func:`...convert.tables.hierarchy.structures_selected`."""
    from ...convert.tables.hierarchy import structures_selected

    labels = structures_selected(atlas.manifest, selector)
    return [atlas.structures[v] for v in labels if v in atlas.structures]


def show_time_point(scene: Any, atlas: Atlas, t: int) -> None:
    """Show time point ``t`` of a series atlas: the scene's frame that its volume sequences
    read it at (:func:`.objects.time_point`)."""
    if getattr(atlas.manifest, "time_points", None):
        scene.frame_current = 1 + int(t)

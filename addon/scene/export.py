"""Exporting an atlas from Blender for other tools: as converted, or with the edited look.

*As converted* (the default) is :func:`...convert.export.export_atlas`: the per-structure VDBs
copied byte for byte, every structure (hidden ones too) with the colours of the colour table,
plus the combined ``atlas.vdb``. *Edited look* writes what the Blender scene shows instead:
the colours as edited, structures hidden (or deleted) in Blender left out, and each grid's
metadata recording the structure's look (:data:`LOOK_METADATA`), which other tools read as
grid attributes: ``opacity`` per ``unit_distance_mm`` (VTK's scalar opacity), the extinction
per mm it amounts to, and the sRGB colour.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...convert.errors import InputError
from ...convert.export import export_atlas, read_level_set, write_combined
from ...convert.manifest import (
    COMBINED_NAME,
    GRID_NAME,
    STRUCTURES_DIR,
    read_manifest,
    write_manifest,
)
from ...convert.output import atomic_folder, check_not_empty, check_not_onto_itself
from ...convert.vdb import newest_file_version, openvdb
from ..plan import looks
from ..plan.transfer import extinction_per_mm
from . import objects
from . import volume_material as materials

#: Grid metadata keys an edited-look export writes on every structure's grid.
LOOK_METADATA = ("color_srgb", "opacity", "unit_distance_mm", "extinction_per_mm")


@dataclass(frozen=True)
class StructureLook:
    """One structure as the Blender scene shows it."""

    color_srgb: tuple[float, float, float]
    opacity: float
    unit_distance_mm: float
    visible: bool


def scene_looks(root: Any) -> dict[int, StructureLook]:
    """The look of every structure of the atlas of ``root`` still in a scene, by label."""
    shown = {}
    for label, obj in objects.structure_objects(root).items():
        shown[label] = StructureLook(
            color_srgb=tuple(
                float(c) for c in obj.get(materials.COLOR_SRGB_PROP, looks.DEFAULT_COLOR_SRGB)
            ),
            opacity=float(obj.get(materials.ALPHA_PROP, looks.DEFAULT_ALPHA)),
            unit_distance_mm=float(
                obj.get(materials.UNIT_DISTANCE_PROP, looks.DEFAULT_UNIT_DISTANCE_MM)
            ),
            visible=not obj.hide_render,
        )
    return shown


def export_edited(
    folder: Path, out: Path, looks: Mapping[int, StructureLook], *, overwrite: bool = False
) -> Path:
    """Write the atlas of ``folder`` to ``out`` with ``looks`` applied (bpy-free).

    Structures missing from ``looks`` or not visible are left out; the others get their
    colour in atlas.json and :data:`LOOK_METADATA` on their grid (in structures/ and in the
    combined ``atlas.vdb``). Atomic, like :func:`...convert.export.export_atlas`.
    """
    folder, out = Path(folder).resolve(), Path(out).absolute()
    manifest = read_manifest(folder)
    check_not_onto_itself(out, folder)
    kept = [s for s in manifest.structures if s.label in looks and looks[s.label].visible]
    if not kept:
        raise InputError("every structure is hidden: show at least one to export the edited look")
    vdb = openvdb()
    with atomic_folder(out, overwrite, "export folder") as tmp:
        (tmp / STRUCTURES_DIR).mkdir()
        grids, level_sets, structures = [], [], []
        for s in kept:
            src = folder / s.file
            if not src.is_file():
                raise InputError(f"the atlas's grid file is missing: {src}")
            look = looks[s.label]
            grid = vdb.read(str(src), GRID_NAME)
            grid.saveFloatAsHalf = bool(manifest.half_float)
            grid["color_srgb"] = tuple(float(c) for c in look.color_srgb)
            grid["opacity"] = float(look.opacity)
            grid["unit_distance_mm"] = float(look.unit_distance_mm)
            grid["extinction_per_mm"] = extinction_per_mm(look.opacity, look.unit_distance_mm)
            level_set = read_level_set(src, s, bool(manifest.half_float))  # --level-set's
            vdb.write(str(tmp / s.file), grids=[g for g in (grid, level_set) if g is not None])
            edited = copy.copy(s)
            edited.color = [float(c) for c in look.color_srgb]
            edited.file_bytes = (tmp / s.file).stat().st_size
            grids.append(grid)
            level_sets.append(level_set)
            structures.append(edited)
        write_combined(grids, structures, tmp / COMBINED_NAME, level_sets)
        manifest.structures = structures
        manifest.combined_file = COMBINED_NAME
        manifest.vdb_file_version = newest_file_version(tmp.rglob("*.vdb"))
        write_manifest(manifest, tmp)
    return out


def export_root(
    root: Any, out: Path, *, overwrite: bool = False, edited_look: bool = False
) -> Path:
    """Export the atlas of ``root`` to ``out``: as converted, or with the scene's edited look.

    A folder that is not empty is refused unless ``overwrite`` (the operator's Overwrite
    option); OutputError then says so.
    """
    out = Path(out)
    folder = objects.atlas_folder(root)
    check_not_onto_itself(out, folder)
    check_not_empty(out, overwrite, "export folder", "turn on Overwrite to replace it")
    if edited_look:
        return export_edited(folder, out, scene_looks(root), overwrite=overwrite)
    return export_atlas(folder, out, overwrite=overwrite)

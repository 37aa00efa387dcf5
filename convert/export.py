"""Exporting a converted atlas for other tools: per-structure VDBs plus one combined file."""

from __future__ import annotations

import shutil
from pathlib import Path

from .errors import InputError
from .manifest import (
    COMBINED_NAME,
    GRID_NAME,
    LEVEL_SET_NAME,
    STRUCTURES_DIR,
    Structure,
    read_manifest,
    write_manifest,
)
from .output import atomic_folder, check_not_onto_itself
from .vdb import newest_file_version, openvdb


def write_combined(
    grids: list, structures: list[Structure], path: Path, level_sets: list | None = None
) -> None:
    """Write the grids into one file, each named after its structure (names made unique), with
    each structure's level set (``level_sets``: one per structure or None) as
    ``<name>.surface``; records the names in each structure's ``combined_grids``."""
    used: set[str] = set()
    copies = []
    level_sets = level_sets if level_sets is not None else [None] * len(grids)
    for grid, level_set, s in zip(grids, level_sets, structures, strict=True):
        name = s.name
        while name in used or (level_set is not None and f"{name}.{LEVEL_SET_NAME}" in used):
            name = f"{name}_{s.label}"
        s.combined_grids = [name]
        pairs = [(grid, name)]
        if level_set is not None:
            s.combined_grids.append(f"{name}.{LEVEL_SET_NAME}")
            pairs.append((level_set, s.combined_grids[1]))
        for g, grid_name in pairs:
            copy = g.copy()  # shallow: shares the tree
            copy.name = grid_name
            copies.append(copy)
            used.add(grid_name)
    openvdb().write(str(path), grids=copies)


def read_level_set(path: Path, structure: Structure, half: bool):
    """The level set grid of a structure's file, or None where the manifest lists none."""
    if LEVEL_SET_NAME not in structure.grids:
        return None
    grid = openvdb().read(str(path), LEVEL_SET_NAME)
    grid.saveFloatAsHalf = half
    return grid


def export_atlas(folder: Path, out: Path, *, overwrite: bool = False) -> Path:
    """Write the atlas of ``folder`` to ``out``: atlas.json, structures/*.vdb and atlas.vdb.

    The per-structure files are copied byte for byte; ``atlas.vdb`` holds every structure's
    grids named after it, as ``convert --combined`` writes it (written by this environment's
    OpenVDB: ``vdb_file_version`` is the newest of the folder's). Atomic: a failure leaves ``out``
    as it was. ``out`` must not exist or be empty unless ``overwrite``.
    """
    folder, out = Path(folder).resolve(), Path(out).absolute()
    manifest = read_manifest(folder)
    check_not_onto_itself(out, folder)
    vdb = openvdb()
    with atomic_folder(out, overwrite, "export folder") as tmp:
        (tmp / STRUCTURES_DIR).mkdir()
        grids, level_sets = [], []
        for s in manifest.structures:
            src = folder / s.file
            if not src.is_file():
                raise InputError(f"the atlas's grid file is missing: {src}")
            shutil.copyfile(src, tmp / s.file)
            grid = vdb.read(str(src), GRID_NAME)
            grid.saveFloatAsHalf = bool(manifest.half_float)
            grids.append(grid)
            level_sets.append(read_level_set(src, s, bool(manifest.half_float)))
        write_combined(grids, manifest.structures, tmp / COMBINED_NAME, level_sets)
        manifest.combined_file = COMBINED_NAME
        manifest.vdb_file_version = newest_file_version(tmp.rglob("*.vdb"))
        write_manifest(manifest, tmp)
    return out

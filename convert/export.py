"""Exporting a converted atlas for other tools: per-structure VDBs plus one combined file."""

from __future__ import annotations

import shutil
from pathlib import Path

from .errors import InputError
from .manifest import (
    COMBINED_NAME,
    GRID_NAME,
    STRUCTURES_DIR,
    Structure,
    read_manifest,
    write_manifest,
)
from .output import atomic_folder, check_not_onto_itself
from .vdb import openvdb


def write_combined(grids: list, structures: list[Structure], path: Path) -> None:
    """Write the grids into one file, each named after its structure (names made unique)."""
    used: set[str] = set()
    copies = []
    for grid, s in zip(grids, structures, strict=True):
        name = s.name if s.name not in used else f"{s.name}_{s.label}"
        used.add(name)
        copy = grid.copy()  # shallow: shares the tree
        copy.name = name
        copies.append(copy)
    openvdb().write(str(path), grids=copies)


def export_atlas(folder: Path, out: Path, *, overwrite: bool = False) -> Path:
    """Write the atlas of ``folder`` to ``out``: atlas.json, structures/*.vdb and atlas.vdb.

    The per-structure files are copied byte for byte; ``atlas.vdb`` holds every structure's
    grid named after it, as ``convert --combined`` writes it. Atomic: a failure leaves ``out``
    as it was. ``out`` must not exist or be empty unless ``overwrite``.
    """
    folder, out = Path(folder).resolve(), Path(out).absolute()
    manifest = read_manifest(folder)
    check_not_onto_itself(out, folder)
    vdb = openvdb()
    with atomic_folder(out, overwrite, "export folder") as tmp:
        (tmp / STRUCTURES_DIR).mkdir()
        grids = []
        for s in manifest.structures:
            src = folder / s.file
            if not src.is_file():
                raise InputError(f"the atlas's grid file is missing: {src}")
            shutil.copyfile(src, tmp / s.file)
            grid = vdb.read(str(src), GRID_NAME)
            grid.saveFloatAsHalf = bool(manifest.half_float)
            grids.append(grid)
        write_combined(grids, manifest.structures, tmp / COMBINED_NAME)
        manifest.combined_file = COMBINED_NAME
        write_manifest(manifest, tmp)
    return out

"""One hemisphere of an atlas, by its hemisphere map: what ``--hemisphere left|right`` keeps.

BrainGlobe atlases say which side each voxel is on: an asymmetric atlas ships a map
(``hemispheres.tiff``: 1 left, 2 right), a symmetric one is split at its array's left-right
midline. A conversion keeps either: the map as ``hemispheres.vdb`` (one float grid,
``hemisphere``, on the structures' voxel lattice) or the word "symmetric" in atlas.json
(``hemispheres``). :func:`hemisphere_mask` then answers, for any box of that lattice, which of
its voxels lie on a side: the combined volume multiplies its sums by it, so one side renders
whatever the shape of the midline. No bpy here.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ArgumentError
from ..manifest import Manifest
from ..vdb import openvdb
from .density import vdb_transform

__all__ = [
    "BRAINGLOBE_MAP",
    "HEMISPHERE_FILE",
    "NO_MAP",
    "SIDES",
    "SYMMETRIC",
    "hemisphere_mask",
    "said_symmetric",
    "write_hemispheres",
]

#: The value of each side in a hemisphere map (BrainGlobe's).
SIDES = {"left": 1, "right": 2}
SYMMETRIC = "symmetric"
HEMISPHERE_FILE = "hemispheres.vdb"
#: A classic BrainGlobe atlas's hemisphere map, beside its annotation.tiff.
BRAINGLOBE_MAP = "hemispheres.tiff"
GRID = "hemisphere"
#: Why an atlas cannot be cut by hemisphere (after "--hemisphere: NAME ").
NO_MAP = (
    "has no hemisphere map and is not known to be symmetric (BrainGlobe atlases tell both): "
    "cut it with --clip-plane instead"
)
#: A box of the lattice, (i, j, k) of its first voxel and its shape: which of its voxels keep.
Mask = Callable[[tuple[int, int, int], tuple[int, int, int]], np.ndarray]


def write_hemispheres(hemispheres: Any, index_to_world: np.ndarray, folder: Path) -> str | None:
    """Keep the field's hemisphere knowledge in the atlas folder; returns atlas.json's
    ``hemispheres`` value (a map is written as :data:`HEMISPHERE_FILE`)."""
    if isinstance(hemispheres, str):
        return hemispheres
    if hemispheres is None:
        return None
    vdb = openvdb()
    grid = vdb.FloatGrid()
    grid.name = GRID
    grid.transform = vdb_transform(index_to_world)
    grid.copyFromArray(np.ascontiguousarray(hemispheres, dtype=np.float32), tolerance=0.0)
    vdb.write(str(folder / HEMISPHERE_FILE), grids=[grid])
    return HEMISPHERE_FILE


def said_symmetric(meta: Any) -> bool:
    """Whether a BrainGlobe atlas's metadata says it is symmetric (``"symmetric": true``)."""
    return isinstance(meta, dict) and meta.get("symmetric") is True


def _source_tells_hemispheres(source: Path) -> bool:
    """Whether the BrainGlobe atlas ``source`` (where it still is) tells its hemispheres: a map
    (:data:`BRAINGLOBE_MAP`), or metadata.json saying it is symmetric. A folder converted from
    it that kept neither was converted before hemisphere maps were kept."""
    if (source / BRAINGLOBE_MAP).is_file():
        return True
    try:
        meta = json.loads((source / "metadata.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return said_symmetric(meta)


def hemisphere_mask(folder: Path, manifest: Manifest, side: str) -> Mask:
    """Which voxels of a box lie on ``side`` (left or right); ArgumentError where the atlas
    does not tell its hemispheres."""
    if side not in SIDES:
        raise ArgumentError(f"--hemisphere must be left or right, got {side!r}")
    how = manifest.hemispheres
    if how is None and _source_tells_hemispheres(Path(manifest.source_path)):
        raise ArgumentError(
            f"--hemisphere: {folder} was converted before hemisphere maps were kept: convert "
            "it again (in the cache: label-volumes cache clear)"
        )
    if how is None:
        raise ArgumentError(f"--hemisphere: {Path(manifest.source_path).name} {NO_MAP}")
    if how == SYMMETRIC:
        return _midline_mask(manifest, side)
    tree = openvdb().read(str(folder / how), GRID)
    value = np.float32(SIDES[side])

    def mask(ijk: tuple[int, int, int], shape: tuple[int, int, int]) -> np.ndarray:
        block = np.zeros(shape, np.float32)
        tree.copyToArray(block, ijk=ijk)
        return block == value

    return mask


def _midline_mask(manifest: Manifest, side: str) -> Mask:
    """A symmetric atlas's sides: world x (RAS: towards the right) below or above the array's
    centre."""
    m = np.asarray(manifest.index_to_world, dtype=np.float64)
    centre = m[0, :3] @ ((np.asarray(manifest.dims, dtype=np.float64) - 1.0) / 2.0)

    def mask(ijk: tuple[int, int, int], shape: tuple[int, int, int]) -> np.ndarray:
        i, j, k = (np.arange(n, dtype=np.float64) + o for n, o in zip(shape, ijk, strict=True))
        x = (m[0, 0] * i[:, None, None] + m[0, 1] * j[None, :, None]
             + m[0, 2] * k[None, None, :])  # fmt: skip
        return (x < centre) if side == "left" else (x > centre)

    return mask

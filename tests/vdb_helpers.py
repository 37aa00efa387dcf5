"""Reading our VDB files back with OpenVDB alone, as another tool would."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from label_volumes.convert.vdb import openvdb


def read_grids(path: Path) -> list:
    """Every grid of a VDB file."""
    grids, _ = openvdb().readAll(str(path))
    return grids


def dense(grid) -> tuple[np.ndarray, tuple[int, int, int]]:
    """The grid's active bounding box as a dense float32 array and its first index."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    shape = tuple(h - low + 1 for low, h in zip(lo, hi, strict=True))
    a = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(a, ijk=lo)
    return a, tuple(lo)

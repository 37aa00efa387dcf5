"""Blocks of voxels: a grid of the means of blocks of another grid's voxels, and where they lie.

A render whose pixels span several voxels cannot show them apart; a grid of blocks of voxels
(their means) integrates the same extinction and emission with as many times fewer voxels as
a block holds. The combined volume (:mod:`.combine`) and the fast-lit light grid
(:mod:`.shadow`) are built from blocks. No bpy here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["Blocks", "block_matrix", "block_mean", "block_sizes"]

#: Blocks' sizes along the three index axes (voxels), or one size for all three.
Blocks = int | tuple[int, int, int]


def block_sizes(f: Blocks) -> tuple[int, int, int]:
    """``f`` as three block sizes, one per index axis (each at least 1)."""
    sizes = (f, f, f) if isinstance(f, int) else f
    return tuple(max(1, int(n)) for n in sizes)  # type: ignore[return-value]


def block_mean(a: np.ndarray, f: Blocks) -> np.ndarray:
    """Means of blocks of ``f`` voxels over the first three axes of ``a`` (sizes multiples of
    the blocks'): a sum of strided views (numpy reduces a reshaped 6-d view of RGB four times
    slower)."""
    fi, fj, fk = block_sizes(f)
    if fi * fj * fk == 1:
        return a
    out = np.zeros((a.shape[0] // fi, a.shape[1] // fj, a.shape[2] // fk, *a.shape[3:]), a.dtype)
    for i in range(fi):
        for j in range(fj):
            for k in range(fk):
                out += a[i::fi, j::fj, k::fk]
    out *= np.float32(1.0 / (fi * fj * fk))
    return out


def block_matrix(matrix: np.ndarray, f: Blocks, lo: Sequence[float] = (0, 0, 0)) -> np.ndarray:
    """The index-to-mm matrix of a grid of blocks of ``f`` voxels of a grid of ``matrix``,
    whose block (0, 0, 0) starts at fine index ``lo``: a block's centre is its voxels' mean."""
    sizes = np.array(block_sizes(f), float)
    to_fine = np.diag([*sizes, 1.0])
    to_fine[:3, 3] = np.asarray(lo, float) + (sizes - 1) / 2
    return matrix @ to_fine

"""A structure's surface as OpenVDB's own surface form: a narrow-band signed distance grid.

The density is smoothed, so a thin structure never reaches 0.5 (a 1-voxel vessel peaks at
0.30) and an iso-0.5 surface drops it. The level set has its zero crossing at the boundary of
the structure's voxels themselves: negative inside, positive outside, in mm, kept as active
voxels only within ``HALF_WIDTH`` voxels of the surface (OpenVDB's narrow band), the
background being plus (outside) or minus (inside) ``HALF_WIDTH`` x the voxel size.

Computed here with numpy rather than with ``FloatGrid.createLevelSetFromPolygons`` (OpenVDB's
mesh-to-volume on a mesh of the voxels' boundary faces), because that scales index-space
distances by the voxel size along x alone (``transform.voxelSize()[0]``), so distances along
the other axes of anisotropic voxels (0.8 x 0.8 x 1.2 mm) would be wrong; here every value is
the exact Euclidean distance in mm from the voxel's centre to the nearest voxel of the other
side (inside or outside). The squared distance is separable, a sum of one cost per axis, so it
is three one-dimensional passes of a minimum (the decomposition of Saito and Toriwaki's exact
distance transform), each over only the few shifts the band needs (3 voxels each way for
cubic voxels): a few dozen numpy operations on the structure's box, about 4x what its
smoothing costs. Distances assume orthogonal index axes, as every reader's direction gives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..manifest import LEVEL_SET_NAME
from ..vdb import openvdb
from .density import LabelVoxels, finish_grid, unravel

#: The band's half width in voxels on each side of the surface: OpenVDB's
#: ``LEVEL_SET_HALF_WIDTH``, what its tools and Houdini's make and expect.
HALF_WIDTH = 3


@dataclass
class LevelSetBlock:
    """Signed distances (mm) on a box starting at voxel index ``origin``.

    Values are clamped to +-``background``; voxels deeper inside than the band hold
    +``background`` too, so that they become inactive, and get their sign from OpenVDB's
    signed flood fill (:func:`level_set_grid`).
    """

    values: np.ndarray
    origin: tuple[int, int, int]
    background: float


def voxel_size(index_to_world: np.ndarray) -> np.ndarray:
    """The edge lengths (mm) of a voxel along i, j, k: the matrix's column norms."""
    return np.linalg.norm(np.asarray(index_to_world, dtype=float)[:3, :3], axis=0)


def band_background(index_to_world: np.ndarray) -> float:
    """The level set's background: HALF_WIDTH x the voxel size, the largest edge of
    anisotropic voxels (so the band is at least HALF_WIDTH voxels wide along every axis)."""
    return float(np.float32(HALF_WIDTH * float(voxel_size(index_to_world).max())))


def level_set_block(
    voxels: LabelVoxels, dims: tuple[int, int, int], index_to_world: np.ndarray
) -> LevelSetBlock:
    """The signed distance to the boundary of one structure's voxels, on its box padded by
    the band."""
    spacing = voxel_size(index_to_world)
    background = band_background(index_to_world)
    # the farthest voxel (per axis) whose distance can be under the background:
    # (t - 1/2) s < background; anything farther is background whatever the other axes add
    reach = [max(1, int(np.ceil(background / s + 0.5)) - 1) for s in spacing]
    ijk = unravel(voxels.flat, dims)
    lo = [int(c.min()) - r for c, r in zip(ijk, reach, strict=True)]
    hi = [int(c.max()) + r + 1 for c, r in zip(ijk, reach, strict=True)]
    inside = np.zeros([h - low for low, h in zip(lo, hi, strict=True)], dtype=bool)
    inside[ijk[0] - lo[0], ijk[1] - lo[1], ijk[2] - lo[2]] = True
    # each voxel's distance to the nearest voxel of the other side
    values = _squared_distance(inside, spacing, reach)
    np.copyto(values, _squared_distance(~inside, spacing, reach), where=inside)
    np.sqrt(values, out=values)
    np.negative(values, out=values, where=inside)
    bg = np.float32(background)
    np.clip(values, -bg, bg, out=values)
    values[values <= -bg] = bg  # the deep interior: inactive, signed by the flood fill
    return LevelSetBlock(values, (lo[0], lo[1], lo[2]), background)


def _squared_distance(mask: np.ndarray, spacing: np.ndarray, reach: list[int]) -> np.ndarray:
    """Per voxel, the squared distance (mm^2) from its centre to the nearest voxel of ``mask``
    (0 on the mask), exact where the nearest is within ``reach`` voxels along every axis and
    infinite beyond.

    The distance to a voxel ``t`` voxels away along an axis of spacing ``s`` is
    ``(|t| - 1/2) s`` along that axis (to its near face): the squared distance is a sum over
    the axes, so the nearest voxel is found one axis at a time.
    """
    d = np.where(mask, np.float32(0), np.float32(np.inf)).astype(np.float32)
    for axis in range(3):
        steps = np.arange(1, reach[axis] + 1, dtype=np.float64)
        costs = (((steps - 0.5) * spacing[axis]) ** 2).astype(np.float32)
        if axis < 2:
            d = _windowed_min(d, axis, costs)
        else:  # along the contiguous axis numpy loops over short rows: run it as axis 0 of a
            # copy (15 % faster in all, measured on the seed atlas)
            first = np.ascontiguousarray(np.moveaxis(d, 2, 0))
            d = np.moveaxis(_windowed_min(first, 0, costs), 0, 2)
    return d


def _windowed_min(f: np.ndarray, axis: int, costs: np.ndarray) -> np.ndarray:
    """``out[x] = min(f[x], min over t of costs[t - 1] + f[x +- t])`` along ``axis``."""
    out = f.copy()
    shifted = np.empty_like(f)  # reused: no new array per shift
    n = f.shape[axis]
    for t, cost in enumerate(costs.tolist(), start=1):
        if t >= n:
            break
        near, far = _span(axis, 0, n - t), _span(axis, t, n)
        for dst, src in ((near, far), (far, near)):
            part = shifted[dst]
            np.add(f[src], np.float32(cost), out=part)
            np.minimum(out[dst], part, out=out[dst])
    return out


def _span(axis: int, start: int, stop: int) -> tuple[slice, ...]:
    s = [slice(None)] * 3
    s[axis] = slice(start, stop)
    return tuple(s)


def level_set_grid(
    block: LevelSetBlock,
    index_to_world: np.ndarray,
    metadata: dict[str, object],
    *,
    half: bool = False,
    name: str = LEVEL_SET_NAME,
):
    """An OpenVDB FloatGrid of class LEVEL_SET from a block: the band's voxels active, the
    rest background, negative inside (signed flood fill), with the density's transform."""
    vdb = openvdb()
    grid = vdb.FloatGrid(block.background)
    # tolerance 0: exactly the voxels holding the background become inactive
    grid.copyFromArray(np.ascontiguousarray(block.values), ijk=block.origin, tolerance=0.0)
    grid.signedFloodFill()
    return finish_grid(grid, vdb.GridClass.LEVEL_SET, index_to_world, metadata, half, name)

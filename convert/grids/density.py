"""From a label array to one sparse, anti-aliased OpenVDB density grid per structure.

Cost grows with the number of voxels, not labels x voxels: the non-zero voxels are sorted by
label once (a radix sort for 16-bit labels), then each structure is cropped to its own bounding
box, padded by the smoothing radius, filled, smoothed and handed to OpenVDB, which keeps only the
voxels above a small tolerance active.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..manifest import GRID_NAME
from ..vdb import openvdb
from .smoothing import kernel_radius, smooth

# Density values this close to zero become inactive background: keeps grids sparse and loses
# well under 0.1 % of a structure's integral.
TOLERANCE = 1e-3


@dataclass
class LabelVoxels:
    """The voxels of one label: flat indices into the i-fastest buffer of the volume."""

    label: int
    flat: np.ndarray

    @property
    def count(self) -> int:
        """Number of voxels with this label."""
        return int(self.flat.size)


def group_voxels(
    labels: np.ndarray, workers: int = 2, wanted: Collection[int] | None = None
) -> Iterator[LabelVoxels]:
    """Yield every non-zero label (or those of ``wanted`` present) with its voxels, in
    increasing label order. With ``wanted``, only their voxels are sorted and held (``convert
    --labels`` then takes the memory of the structures it makes, not of the whole field's).

    ``labels`` is indexed [i, j, k]; flat indices are ``i + nx * (j + ny * k)``, increasing
    within each label (except for a field reversed along i, below). The volume is cut into
    ``workers`` slabs sorted in parallel threads (numpy releases the GIL), whose groups are then
    joined label by label.

    A field that :meth:`..labelfield.LabelField.right_handed` reversed along i (a view with a
    negative first stride) is read in the file's own order, without the copy that flattening the
    reversed view would make, and its flat indices are mapped to the reversed frame.
    """
    flip = labels.strides[0] < 0
    if flip:
        labels = labels[::-1]  # the file's own order: a view again
    buf = np.ravel(labels, order="F")  # a view for the Fortran-ordered arrays readers give
    edges = np.linspace(0, buf.size, max(1, workers) + 1).astype(np.int64)
    nx = labels.shape[0] if flip else 0
    keep = None if wanted is None else np.array(sorted(set(wanted) - {0}), dtype=np.int64)
    with ThreadPoolExecutor(max(1, workers)) as pool:
        slab = partial(_sorted_slab, buf, flip_nx=nx, keep=keep)
        parts = list(pool.map(slab, edges[:-1], edges[1:]))
    parts = [p for p in parts if p[1].size]
    if not parts:
        return
    labels_all = np.unique(np.concatenate([p[1][p[2]] for p in parts]))
    for label in labels_all:
        pieces = []
        for flat, values, starts in parts:
            n = np.searchsorted(values[starts], label)
            if n < len(starts) and values[starts[n]] == label:
                end = starts[n + 1] if n + 1 < len(starts) else values.size
                pieces.append(flat[starts[n] : end])
        yield LabelVoxels(int(label), pieces[0] if len(pieces) == 1 else np.concatenate(pieces))


def _sorted_slab(
    buf: np.ndarray, lo: int, hi: int, flip_nx: int = 0, keep: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """Flat indices of the slab's non-zero voxels (of the labels in ``keep``, where given)
    sorted by label, the labels, group starts; with ``flip_nx``, index i of the flat indices
    is reversed (i -> flip_nx - 1 - i)."""
    if keep is None:
        flat = np.flatnonzero(buf[lo:hi])
    else:  # a few million voxels at a time: np.isin's temporaries stay small
        step, found = 1 << 22, [np.zeros(0, np.int64)]
        for a in range(lo, hi, step):
            found.append(np.flatnonzero(np.isin(buf[a : min(a + step, hi)], keep)) + (a - lo))
        flat = np.concatenate(found)
    values = buf[lo:hi][flat]
    flat += lo
    if flip_nx:
        flat += flip_nx - 1 - 2 * (flat % flip_nx)
    if values.dtype.itemsize > 2 and values.size and values.min() >= 0 and values.max() < 65536:
        values = values.astype(np.uint16)  # 16-bit keys take numpy's radix sort
    order = np.argsort(values, kind="stable")
    flat, values = flat[order], values[order]
    starts = np.concatenate(([0], np.flatnonzero(np.diff(values)) + 1)) if values.size else values
    return flat, values, starts.astype(np.int64)


def unravel(flat: np.ndarray, dims: tuple[int, int, int]) -> tuple[np.ndarray, ...]:
    """The (i, j, k) index arrays of flat i-fastest indices."""
    nx, ny, _ = dims
    k, rem = np.divmod(flat, nx * ny)
    j, i = np.divmod(rem, nx)
    return i, j, k


def world_bounds(ijk: tuple[np.ndarray, ...], index_to_world: np.ndarray) -> list[list[float]]:
    """Exact [[xmin, ymin, zmin], [xmax, ymax, zmax]] of the voxel centres' world positions."""
    lo, hi = [], []
    for row in np.asarray(index_to_world, dtype=float)[:3]:
        if np.count_nonzero(row[:3]) <= 1:  # axis-aligned: the extreme indices suffice
            axis = int(np.argmax(np.abs(row[:3])))
            c = ijk[axis]
            ends = np.array([c.min(), c.max()], dtype=float) * row[axis] + row[3]
            lo.append(float(ends.min()))
            hi.append(float(ends.max()))
            continue
        w = row[3] + sum(row[a] * ijk[a].astype(np.float64) for a in range(3) if row[a])
        lo.append(float(w.min()))
        hi.append(float(w.max()))
    return [lo, hi]


#: Cells per axis of a structure's coarse occupancy (atlas.json ``occupancy``), and the share
#: of a cell its voxels must fill to count (thin fringes, which render faint, do not).
OCCUPANCY_CELLS = 8
OCCUPANCY_FILL = 0.25


def occupancy_bits(
    ijk: tuple[np.ndarray, ...], index_to_world: np.ndarray, bbox_world: list[list[float]]
) -> str:
    """Which cells of an ``OCCUPANCY_CELLS``^3 grid over the world box ``bbox_world`` the
    structure's voxels fill to at least ``OCCUPANCY_FILL`` (every cell it touches, for a
    structure too thin to fill any), as hex of the packed bits (cell ``(a, b, c)`` is bit
    ``a + n b + n^2 c``, in ``np.packbits`` order): its shape at an eighth of its extent, for
    framing it and placing its label without reading its grid."""
    n = OCCUPANCY_CELLS
    m = np.asarray(index_to_world, dtype=np.float64)
    lo = np.asarray(bbox_world[0], dtype=np.float64)
    size = np.maximum(np.asarray(bbox_world[1], dtype=np.float64) - lo, 1e-12)
    cell = np.zeros(len(ijk[0]), dtype=np.int64)
    for axis, scale in enumerate((1, n, n * n)):
        w = m[axis, 3] + sum(m[axis, a] * ijk[a].astype(np.float32) for a in range(3) if m[axis, a])
        c = np.floor((w - lo[axis]) / size[axis] * n).astype(np.int64)
        cell += np.clip(c, 0, n - 1) * scale
    counts = np.bincount(cell, minlength=n**3)
    voxel_volume = abs(float(np.linalg.det(m[:3, :3])))
    cell_voxels = float(np.prod(size / n)) / voxel_volume  # how many voxels a cell spans
    bits = counts >= OCCUPANCY_FILL * cell_voxels
    if not bits.any():  # a thin structure: every cell it touches
        bits = counts > 0
    return np.packbits(bits).tobytes().hex()


@dataclass
class DensityBlock:
    """A structure's smoothed indicator on a padded box starting at voxel index ``origin``."""

    values: np.ndarray
    origin: tuple[int, int, int]
    bbox_world: list[list[float]]
    #: Which cells of an OCCUPANCY_CELLS^3 grid over ``bbox_world`` hold voxels (see
    #: :func:`occupancy_bits`).
    occupancy: str | None = None


def density_block(
    voxels: LabelVoxels, dims: tuple[int, int, int], sigma: float, index_to_world: np.ndarray
) -> DensityBlock:
    """Crop, fill and smooth one structure; values sum to its voxel count."""
    ijk = unravel(voxels.flat, dims)
    pad = kernel_radius(sigma)
    lo = [int(c.min()) - pad for c in ijk]
    hi = [int(c.max()) + pad + 1 for c in ijk]
    block = np.zeros([h - low for low, h in zip(lo, hi, strict=True)], dtype=np.float32)
    block[ijk[0] - lo[0], ijk[1] - lo[1], ijk[2] - lo[2]] = 1.0
    values = smooth(block, sigma) if sigma > 0 else block
    np.clip(values, 0.0, 1.0, out=values)
    bbox = world_bounds(ijk, index_to_world)
    return DensityBlock(
        values, (lo[0], lo[1], lo[2]), bbox, occupancy_bits(ijk, index_to_world, bbox)
    )


def vdb_transform(index_to_world: np.ndarray):
    """OpenVDB's linear transform for a column-vector index-to-world matrix (mm)."""
    m = np.asarray(index_to_world, dtype=float)
    return openvdb().createLinearTransform(m.T.tolist())  # OpenVDB uses row vectors


def density_grid(
    block: DensityBlock,
    index_to_world: np.ndarray,
    metadata: dict[str, object],
    *,
    half: bool = False,
    name: str = GRID_NAME,
):
    """An OpenVDB FloatGrid (FOG_VOLUME) holding a density block, with metadata."""
    vdb = openvdb()
    grid = vdb.FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(block.values), ijk=block.origin, tolerance=TOLERANCE)
    return finish_grid(grid, vdb.GridClass.FOG_VOLUME, index_to_world, metadata, half, name)


def finish_grid(
    grid, grid_class, index_to_world: np.ndarray, metadata: dict[str, object], half: bool, name: str
):
    """Give a filled grid its name, class, transform, precision and metadata; returns it."""
    grid.name = name
    grid.gridClass = grid_class
    grid.transform = vdb_transform(index_to_world)
    grid.saveFloatAsHalf = half
    for key, value in metadata.items():
        grid[key] = value
    return grid

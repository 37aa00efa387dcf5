"""Surface nets over a label array on disk (OME-Zarr, BrainGlobe version 3), slab by slab.

:func:`chunked_surfaces` makes the shared interface mesh that :func:`.surface_nets.label_surfaces`
makes of an array in memory, from one read of the array, a slab of chunks along k at a time
(:meth:`~..grids.chunked.ChunkedLabels.slabs`). Unsmoothed, ``vtkSurfaceNets3D`` makes one quad
across each pair of neighbouring voxels of different labels, both inside the window it is given,
with its corners at the centres of the four voxel cells (cubes between eight voxel centres)
around that pair; it pads the window with cells of its own, as at the field's border. Where a
cell's eight voxels are locally non-manifold it makes several coincident vertices there, each
used by some of the cell's twelve edges' quads, and decides from those eight voxels alone (the
tests compare with the in-memory mesh, vertex for vertex, on random voxels). So:

* a tile of the field, meshed in a window one voxel larger on every side (the overlap), holds
  every quad whose voxel pair starts in the tile, each corner cell with all its eight voxels:
  each tile keeps those quads (the quad's centre, rounded down, is the first voxel of its pair),
  so every quad is made once, with the vertices the whole field would give it;
* every vertex is named by its cell in the whole field and the first of the cell's edges whose
  quads use it, which welds the tiles' pieces into one mesh: the very quads, vertices and label
  pairs of the in-memory path, in another order. Smoothing, decimation and the split into
  structures then run on it unchanged.

Each slab's tiles start with the last two voxel planes of the slab before (kept from it), so
each chunk is read once, and each tile's window is copied from the slab's chunks: the slab is
never assembled whole. Peak memory: one slab of chunks, one tile's VTK run (at most about
:data:`TILE_VOXELS` voxels, 8 bytes each as VTK is given them) and the mesh itself (the quads'
vertex keys with their label pairs: 48 bytes a quad), never the whole volume. Measured for
the whole ``mesh`` command (100 MB of it the imports), chunks 64^3: a 512 x 512 x 256 uint32
image of 300 cells 250 MB (the same field in memory: 990 MB); 1024 x 1024 x 512 (2 GB) of
2,000 cells, 4.9 M triangles, 0.8 GB, most of it the mesh.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..grids.chunked import ChunkedLabels
from ..labelfield import present_labels

#: About the most voxels one vtkSurfaceNets3D run is given: a slab is meshed in tiles of whole
#: chunks (at least one chunk column), each with its one-voxel overlap.
TILE_VOXELS = 1 << 22
#: Vertex keys: a cell's number times this, plus its first edge using the vertex (below 24).
_EDGE_SLOTS = 24

Surfaces = tuple[np.ndarray, np.ndarray, np.ndarray]


def chunked_surfaces(
    labels: ChunkedLabels,
    wanted: Sequence[int] | None,
    progress: Callable[[str], None] = lambda step: None,
) -> Surfaces:
    """Unsmoothed interfaces of ``wanted`` labels (None: every label) of a chunked array, as
    :func:`.surface_nets.label_surfaces` gives them: points (N, 3) float32 in index space
    (the array's right-handed frame, ``labels.reversed_axis`` applied), quads (M, 4) int64 and
    label pairs (M, 2) int64 (the first label on the side the quad's normal leaves)."""
    shape = labels.shape
    keep = None if wanted is None else np.unique(np.asarray(list(wanted), np.int64))
    keys: list[np.ndarray] = []
    pairs: list[np.ndarray] = []
    count = -(-shape[2] // labels.chunk_shape[2])
    for slab in _slabs(labels):  # not enumerate(): its cached tuple would keep a slab alive
        progress(f"surface nets, slab {slab.number} of {count}")
        owned_k = _owned(slab.start, slab.start + slab.depth, shape[2])
        for (i0, i1), (j0, j1) in _tiles(shape, labels.chunk_shape, slab.depth):
            wi, wj = max(i0 - 1, 0), max(j0 - 1, 0)
            window = slab.window((wi, min(i1 + 1, shape[0])), (wj, min(j1 + 1, shape[1])))
            owned = ((i0, i1), (j0, j1), owned_k)
            found = _tile_quads(window, (wi, wj, slab.start), owned, keep, shape)
            if found is not None:
                keys.append(found[0])
                pairs.append(found[1])
        del slab  # before the next slab is read
    if not keys:
        return np.zeros((0, 3), np.float32), np.zeros((0, 4), np.int64), np.zeros((0, 2), np.int64)
    progress("welding")
    corners, faces = np.concatenate(keys), np.concatenate(pairs)
    keys.clear()  # the pieces go before the weld's sort
    pairs.clear()
    return _weld(corners, faces, shape, labels.reversed_axis)


def _owned(w0: int, w1: int, n: int) -> tuple[int, int]:
    """The first voxels of pairs a window [w0, w1) along an axis of n voxels owns: all but its
    first and last planes (the overlaps), except at the field's border."""
    return (w0 + 1 if w0 > 0 else 0), (w1 - 1 if w1 < n else n)


@dataclass
class _Slab:
    """A slab of chunks (blocks [i, j, k] by their (i, j) origin) after the last two voxel
    planes of the slab before (``carry``): planes ``start`` .. ``start + depth`` of the field;
    ``number`` counts the slabs from 1."""

    blocks: dict[tuple[int, int], np.ndarray]
    carry: np.ndarray
    start: int
    depth: int
    chunk: tuple[int, int, int]
    number: int

    def window(
        self, i: tuple[int, int], j: tuple[int, int], k: tuple[int, int] | None = None
    ) -> np.ndarray:
        """Voxels [i0, i1) x [j0, j1) x (planes k0 .. k1 of the slab's depth, default all) as
        one array in Fortran order."""
        k0, k1 = k or (0, self.depth)
        out = np.empty((i[1] - i[0], j[1] - j[0], k1 - k0), self.carry.dtype, order="F")
        c = self.carry.shape[2]
        if k0 < c:
            out[:, :, : c - k0] = self.carry[i[0] : i[1], j[0] : j[1], k0:k1]
        ci, cj, _ = self.chunk
        if k1 <= c:
            return out
        for bi in range(i[0] - i[0] % ci, i[1], ci):
            for bj in range(j[0] - j[0] % cj, j[1], cj):
                block = self.blocks[(bi, bj)]
                a0, a1 = max(i[0], bi), min(i[1], bi + block.shape[0])
                b0, b1 = max(j[0], bj), min(j[1], bj + block.shape[1])
                part = block[a0 - bi : a1 - bi, b0 - bj : b1 - bj, max(k0 - c, 0) : k1 - c]
                out[a0 - i[0] : a1 - i[0], b0 - j[0] : b1 - j[0], max(c - k0, 0) :] = part
        return out


def _slabs(labels: ChunkedLabels) -> Iterator[_Slab]:
    """Each slab of chunks, with the last two voxel planes of the one before; each chunk read
    once, a slab in memory (and the planes carried), never assembled whole."""
    ni, nj, _ = labels.shape
    carry = np.zeros((ni, nj, 0), labels.dtype, order="F")
    for chunks in labels.slabs():  # not enumerate(): its cached tuple would keep a slab alive
        k0 = chunks[0][0][2]
        depth = chunks[0][1].shape[2] + carry.shape[2]
        blocks = {(i0, j0): block for (i0, j0, _), block in chunks}
        del chunks
        number = k0 // labels.chunk_shape[2] + 1
        slab = _Slab(blocks, carry, k0 - carry.shape[2], depth, labels.chunk_shape, number)
        carry = slab.window((0, ni), (0, nj), (max(depth - 2, 0), depth))
        yield slab
        del slab, blocks


def _tiles(
    shape: tuple[int, int, int], chunk: tuple[int, int, int], depth: int
) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The (i, j) ranges a slab's tiles own: whole chunks, about TILE_VOXELS a window with its
    overlap (at least one chunk column), more along i first."""
    ni, nj, _ = shape
    ci, cj, _ = chunk
    columns = max(1, TILE_VOXELS // ((ci + 2) * (cj + 2) * depth))
    along_i = min(-(-ni // ci), columns)
    along_j = max(1, min(-(-nj // cj), columns // along_i))
    ti, tj = along_i * ci, along_j * cj
    return [
        ((i0, min(i0 + ti, ni)), (j0, min(j0 + tj, nj)))
        for j0 in range(0, nj, tj)
        for i0 in range(0, ni, ti)
    ]


def _tile_quads(
    window: np.ndarray,
    origin: tuple[int, int, int],
    owned: tuple[tuple[int, int], ...],
    keep: np.ndarray | None,
    shape: tuple[int, int, int],
) -> tuple[np.ndarray, np.ndarray] | None:
    """The quads of one tile's window (at ``origin`` in the field) that the tile owns (their
    voxel pair starts in the ``owned`` ranges): their corners as field-wide vertex keys (M, 4)
    and their label pairs (M, 2); None where it has none."""
    from . import surface_nets

    present = present_labels(window)
    if keep is not None:
        present = present[np.isin(present, keep)]
    if not len(present):
        return None
    points, quads, pairs = surface_nets.label_surfaces(window, present.tolist())
    if not len(quads):
        return None
    offset = np.asarray(origin, np.int64)
    centre = points[quads].astype(np.float64).mean(axis=1)
    first = np.floor(centre)  # the pair's first voxel; its axis: where the centre is halfway
    cells = np.floor(points).astype(np.int64)  # in the window: -1 .. its size
    # each corner's edge within its cell: the axis, then which of the cell's four along it
    step = first.astype(np.int64)[:, None, :] - cells[quads]  # (M, 4, 3): 0 or 1
    edge = 8 * np.argmax(centre - first, axis=1)[:, None] + step @ np.array([1, 2, 4])
    slot = np.full(len(points), _EDGE_SLOTS, np.int64)
    np.minimum.at(slot, quads.ravel(), edge.ravel())  # a vertex: the first edge using it
    first += offset
    mine = np.ones(len(quads), bool)
    for axis, (lo, hi) in enumerate(owned):
        mine &= (first[:, axis] >= lo) & (first[:, axis] < hi)
    cells += offset + 1  # 0 .. n in the field: the padding cells too
    ni, nj, _ = shape
    key = (cells[:, 0] + (ni + 1) * (cells[:, 1] + (nj + 1) * cells[:, 2])) * _EDGE_SLOTS + slot
    return key[quads[mine]], pairs[mine]


def _weld(
    keys: np.ndarray, pairs: np.ndarray, shape: tuple[int, int, int], reversed_axis: int | None
) -> Surfaces:
    """One mesh from quads given by vertex keys (each vertex at its cell's centre), in the
    right-handed frame where an index axis is read reversed (the quads then turned around)."""
    ni, nj, _ = shape
    flat = keys.reshape(-1)
    order = np.argsort(flat)
    ordered = flat[order]
    new = np.empty(len(flat), bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    named = ordered[new]  # every vertex key once, ascending (as np.unique, with less memory)
    del ordered
    quads = np.empty(len(flat), np.int64)
    quads[order] = np.cumsum(new) - 1
    quads = quads.reshape(-1, 4)
    rest, i = np.divmod(named // _EDGE_SLOTS, ni + 1)
    k, j = np.divmod(rest, nj + 1)
    points = np.stack([i, j, k], axis=1).astype(np.float32) - np.float32(0.5)  # cell - 1 + 0.5
    if reversed_axis is not None:
        points[:, reversed_axis] = (shape[reversed_axis] - 1) - points[:, reversed_axis]
        quads = np.ascontiguousarray(quads[:, ::-1])  # a mirror turns the faces inside out
    return points, quads, pairs

"""From the one shared interface mesh to one mesh per structure, on every core.

Each face of the shared mesh lies between two labels. A structure's mesh is its faces, turned
around where it is the pair's second label (so every normal points out of it), with its own
compact vertex numbering, its vertices in world mm, its quads split into triangles and its
vertex normals: :func:`structure_meshes` does that for every structure, the big ones on two
worker threads (numpy's gathers and ``np.add.at`` release the GIL), the small ones meanwhile in
the calling thread.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

#: Threads for the per-structure work (the machines we target have two cores or more).
WORKERS = 2
#: Structures of fewer faces are done one after another in the calling thread.
SMALL_FACES = 20_000


@dataclass
class Piece:
    """One structure's faces of the shared mesh, in its own vertex numbering."""

    used: np.ndarray  # (n,) shared-mesh vertex of each of its vertices, ascending
    corners: list[np.ndarray]  # k arrays (F,): each face's corners in its numbering, outward
    flipped: np.ndarray  # (F,) bool: turned around (the structure is the pair's second label)


def structure_meshes(
    points: np.ndarray,
    faces: np.ndarray,
    pairs: np.ndarray,
    labels: Iterable[int],
    index_to_world: np.ndarray,
) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """Each of ``labels`` that has faces: (vertices (n, 3) float32 in world mm, triangles (T, 3)
    uint32 wound outward, unit vertex normals (n, 3) float32 or None), from a shared mesh of
    ``points`` (N, 3) in index space, faces (M, k) of 3 or 4 corners and label pairs (M, 2).

    Quads are split along their shorter diagonal in world mm, the same way for both structures
    that share one (see :func:`_split_along`), and give the normals (area-weighted over the
    quads around each vertex)."""
    wanted = np.array(sorted(set(labels)), dtype=np.int64)
    if not len(faces) or not len(wanted):
        return {}
    faces = np.ascontiguousarray(faces)
    world = _to_world(points, index_to_world)
    local = threading.local()  # each thread's scratch arrays over the shared vertices

    def batch(slots: list[int]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None] | None]:
        out = []  # slots: places among ``wanted``
        for n in slots:
            ids = [order[bounds[n] : bounds[n + 1]] for order, bounds in sides]
            piece = _piece(faces, ids, len(points), local)
            out.append(None if piece is None else _place(piece, world))
        return out

    with ThreadPoolExecutor(WORKERS) as pool:
        sides = list(pool.map(lambda side: _by_label(pairs[:, side], wanted), (0, 1)))
        sizes = sum(np.diff(bounds[: len(wanted) + 1]) for _, bounds in sides)
        big = [n for n in range(len(wanted)) if sizes[n] >= SMALL_FACES]
        futures = {n: pool.submit(batch, [n]) for n in big}
        # small structures are many short numpy calls that hold the GIL: threads would only
        # slow them, so this thread does them one after another meanwhile
        small = [n for n in range(len(wanted)) if sizes[n] < SMALL_FACES]
        results = dict(zip(small, batch(small), strict=True))
        results.update((n, future.result()[0]) for n, future in futures.items())
    return {int(wanted[n]): m for n, m in sorted(results.items()) if m is not None}


def _by_label(labels: np.ndarray, wanted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The faces in order of their label's place among ``wanted``, and where each one's run
    starts (the unwanted last)."""
    slot = _slots(np.ascontiguousarray(labels), wanted)
    order = np.argsort(slot, kind="stable")  # a radix sort for 16-bit slots: linear
    bounds = np.zeros(len(wanted) + 2, np.int64)
    np.cumsum(np.bincount(slot, minlength=len(wanted) + 1), out=bounds[1:])
    return order, bounds


def _piece(
    faces: np.ndarray, ids: list[np.ndarray], count: int, local: threading.local
) -> Piece | None:
    """One structure's faces: ``ids`` of those (M, k) where it is the first label, then the
    second, among faces whose corners number ``count`` shared vertices."""
    if not len(ids[0]) and not len(ids[1]):
        return None
    # whole rows of the faces (one gather each), a face turned around: its corners reversed
    rows = (faces[ids[0]], faces[ids[1]][:, ::-1])
    columns = [np.concatenate([rows[0][:, c], rows[1][:, c]]) for c in range(faces.shape[1])]
    used, numbered = _renumber(columns, count, local)
    flipped = np.repeat(np.array([False, True]), [len(ids[0]), len(ids[1])])
    return Piece(used, numbered, flipped)


def _to_world(points: np.ndarray, index_to_world: np.ndarray) -> list[np.ndarray]:
    """x, y, z columns (float32, world mm) of points (N, 3) in index space, on two threads
    (float32 arithmetic: off by about 1e-7 of a coordinate, 1e-5 mm over an atlas 100 mm
    across, and the same for every structure sharing a vertex)."""
    m = np.asarray(index_to_world, np.float64).astype(np.float32)
    half = (len(points) + 1) // 2
    out = [np.empty(len(points), np.float32) for _ in range(3)]

    def part(lo: int) -> None:
        p = points[lo : lo + half]
        for a in range(3):
            column = out[a][lo : lo + half]
            column[:] = m[a, 3]
            for b in range(3):
                if m[a, b]:  # axis-aligned fields skip most of the nine products
                    column += m[a, b] * p[:, b]

    with ThreadPoolExecutor(WORKERS) as pool:
        list(pool.map(part, (0, half)))
    return out


def _place(
    piece: Piece, world: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A piece's vertices in world mm (from the shared ``world`` columns), its triangles and
    (for quads) its vertex normals."""
    columns = [c[piece.used] for c in world]
    verts = np.stack(columns, axis=1)
    if len(piece.corners) == 3:
        return verts, np.stack(piece.corners, axis=1).astype(np.uint32), None
    diagonals = _diagonals(columns, piece.corners)
    normals = quad_normals(diagonals, piece.corners, len(verts))
    return verts, triangulate(piece.corners, _split_along(diagonals, piece.flipped)), normals


def split_quads(points: np.ndarray, quads: np.ndarray, index_to_world: np.ndarray) -> np.ndarray:
    """Triangles (2M, 3) uint32 of quads (M, 4) of points (N, 3) in index space, each split
    along its shorter diagonal in world mm: quad n gives triangles n and M + n."""
    columns = _to_world(points, index_to_world)
    corners = list(np.ascontiguousarray(np.asarray(quads).T))
    alt = _split_along(_diagonals(columns, corners), np.zeros(len(quads), bool))
    return triangulate(corners, alt)


Diagonals = tuple[list[np.ndarray], list[np.ndarray]]


def _diagonals(columns: list[np.ndarray], quads: list[np.ndarray]) -> Diagonals:
    """Each quad's diagonals, corner 0 to 2 and corner 1 to 3, as x, y, z columns."""
    return (
        [c[quads[2]] - c[quads[0]] for c in columns],
        [c[quads[3]] - c[quads[1]] for c in columns],
    )


def _split_along(diagonals: Diagonals, flipped: np.ndarray) -> np.ndarray:
    """Per quad, True to split along corners 1-3: the shorter diagonal. A quad turned around has
    its corners 0-2 where the other side has 1-3 (bit-identical lengths, so both sides agree),
    and a tie goes to the other side's corners 0-2 too."""
    d02 = sum(np.square(d) for d in diagonals[0])
    d13 = sum(np.square(d) for d in diagonals[1])
    return np.where(flipped, d02 >= d13, d02 > d13)


def quad_normals(diagonals: Diagonals, corners: list[np.ndarray], count: int) -> np.ndarray:
    """Unit vertex normals (count, 3) float32 of a quad mesh from its :func:`_diagonals` and four
    corner columns: the sum of the vector areas of the quads around each vertex (each the cross
    product of its diagonals: twice its area, which the normalising does not mind)."""
    d1, d2 = diagonals
    area = [d1[(a + 1) % 3] * d2[(a + 2) % 3] - d1[(a + 2) % 3] * d2[(a + 1) % 3] for a in range(3)]
    sums = [np.zeros(count, np.float32) for _ in range(3)]
    for total, weights in zip(sums, area, strict=True):
        for index in corners:
            np.add.at(total, index, weights)  # unlike np.bincount, releases the GIL
    length = np.sqrt(sums[0] * sums[0] + sums[1] * sums[1] + sums[2] * sums[2])
    length[length == 0] = 1.0
    return np.stack([total / length for total in sums], axis=1)


def triangulate(quads: list[np.ndarray], alt: np.ndarray) -> np.ndarray:
    """Two triangles (uint32) per quad given as its four corner columns: (0, 1, 2) and
    (0, 2, 3), or where ``alt`` (0, 1, 3) and (1, 2, 3)."""
    q = quads
    m = len(alt)
    out = np.empty((2 * m, 3), np.uint32)
    out[:m, 0], out[:m, 1], out[:m, 2] = q[0], q[1], np.where(alt, q[3], q[2])
    out[m:, 0], out[m:, 1], out[m:, 2] = np.where(alt, q[1], q[0]), q[2], q[3]
    return out


def _renumber(
    corners: list[np.ndarray], count: int, local: threading.local
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The shared vertices ``corners`` use (ascending) and the corners in that numbering."""
    lo = min(int(c.min()) for c in corners)
    hi = max(int(c.max()) for c in corners) + 1
    total = sum(len(c) for c in corners)
    if hi - lo > 16 * total:  # a small structure spread over the numbering: sort it
        used, inverse = np.unique(np.concatenate(corners), return_inverse=True)
        numbered = inverse.reshape(-1)
        return used, [numbered[k * len(c) : (k + 1) * len(c)] for k, c in enumerate(corners)]
    if not hasattr(local, "mark"):
        local.mark = np.zeros(count, bool)  # the vertices one structure's faces use
        local.remap = np.zeros(count, np.intp)  # vertex -> its number in that structure
    mark, remap = local.mark, local.remap
    for c in corners:
        mark[c] = True
    used = np.flatnonzero(mark[lo:hi]) + lo  # ascending, as np.unique gives them
    mark[used] = False
    remap[used] = np.arange(len(used))
    return used, [remap[c] for c in corners]


def _slots(sides: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Each side's index among ``wanted`` (sorted), ``len(wanted)`` where not wanted; 16-bit
    where few labels are wanted (a lookup table where the labels are small)."""
    dtype = np.uint16 if len(wanted) < 65535 else np.int64
    lo, hi = (int(sides.min()), int(sides.max())) if len(sides) else (0, 0)
    if lo >= 0 and hi < (1 << 24):
        table = np.full(hi + 1, len(wanted), dtype)
        inside = wanted[(wanted >= 0) & (wanted <= hi)]
        table[inside] = np.searchsorted(wanted, inside)
        return table[sides]
    slot = np.searchsorted(wanted, sides)
    slot[slot >= len(wanted)] = 0
    return np.where(wanted[slot] == sides, slot, len(wanted)).astype(dtype)

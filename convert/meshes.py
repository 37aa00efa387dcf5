"""Per-structure surface meshes from a label field, with boundaries neighbours share exactly.

One pass of VTK's ``vtkSurfaceNets3D`` over every label gives one quad mesh of all interfaces:
each face lies between two labels (``BoundaryLabels``: the first is on the side its normal points
away from, 0 is the background). Smoothing runs once on that whole mesh (windowed sinc on the
quads, non-manifold junctions included), so a vertex two structures share moves once and their
surfaces stay welded: no gaps, no overlaps. Each structure's mesh is then its faces (flipped
where it is the second label), triangulated, re-indexed and placed in world mm by the field's
(right-handed) index-to-world matrix, so normals point outward whatever the file's handedness.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .errors import ArgumentError
from .labelfield import LabelField

#: Windowed-sinc iterations by default (measured on the seed atlas: mean angle between
#: neighbouring triangles 11.2 degrees, every structure of 1,000+ voxels within 5 % of its
#: voxel volume; 0 gives the exact voxel-step surface).
DEFAULT_MESH_SMOOTHING = 25
#: The windowed-sinc pass band (smaller is smoother).
PASS_BAND = 0.001
MAX_MESH_SMOOTHING = 200


@dataclass
class Mesh:
    """A closed triangle mesh in world mm; triangles wind counter-clockwise seen from outside."""

    vertices: np.ndarray  # (N, 3) float32
    triangles: np.ndarray  # (M, 3) uint32

    @property
    def triangle_count(self) -> int:
        """Number of triangles."""
        return len(self.triangles)

    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals (N, 3) float32."""
        columns = np.ascontiguousarray(self.vertices.T, dtype=np.float64)  # x, y, z rows
        corners = [np.ascontiguousarray(self.triangles[:, k], dtype=np.intp) for k in range(3)]
        # 1-D gathers per coordinate: several times faster than gathering (M, 3) rows
        x0, y0, z0 = (c[corners[0]] for c in columns)
        x1, y1, z1 = (c[corners[1]] - c0 for c, c0 in zip(columns, (x0, y0, z0), strict=True))
        x2, y2, z2 = (c[corners[2]] - c0 for c, c0 in zip(columns, (x0, y0, z0), strict=True))
        face = (y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2)  # twice the areas
        normals = np.zeros((len(self.vertices), 3))
        for axis, weights in enumerate(face):
            for index in corners:
                normals[:, axis] += np.bincount(index, weights, minlength=len(normals))
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return (normals / np.where(length > 0, length, 1.0)).astype(np.float32)


def check_mesh_options(smoothing: int, decimate: float | None) -> None:
    """Refuse unusable smoothing or decimation values (ArgumentError, exit code 2)."""
    if not isinstance(smoothing, int) or not 0 <= smoothing <= MAX_MESH_SMOOTHING:
        raise ArgumentError(
            f"--mesh-smoothing must be an iteration count from 0 to {MAX_MESH_SMOOTHING}, "
            f"got {smoothing!r}"
        )
    if decimate is not None and not (0.0 < decimate <= 1.0):
        raise ArgumentError(
            f"--decimate is the fraction of triangles to keep, in (0, 1], got {decimate!r}"
        )


def extract_meshes(
    field: LabelField,
    labels: Iterable[int],
    *,
    smoothing: int = DEFAULT_MESH_SMOOTHING,
    decimate: float | None = None,
    progress: Callable[[str], None] = lambda step: None,
) -> dict[int, Mesh]:
    """One closed, outward-facing mesh in world mm for each of ``labels`` present in ``field``.

    ``field`` must be right-handed (:meth:`LabelField.right_handed`). ``decimate`` keeps about
    that fraction of the triangles of every shared interface, with interface borders (the
    junctions between three structures) kept, so neighbours stay welded.
    """
    from . import surface_nets

    check_mesh_options(smoothing, decimate)
    wanted = sorted({int(v) for v in labels})
    progress("surface nets and smoothing")
    points, quads, pairs = surface_nets.label_surfaces(field.labels, wanted, smoothing, PASS_BAND)
    triangles, tri_pairs = split_quads(points, quads, pairs)
    if decimate is not None and decimate < 1.0:
        progress("decimating")
        points, triangles, tri_pairs = surface_nets.decimate(points, triangles, tri_pairs, decimate)
    m = field.index_to_world()
    world = (points.astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
    progress("splitting")
    return split_by_label(world, triangles, tri_pairs, wanted)


def split_quads(
    points: np.ndarray, quads: np.ndarray, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate quads along their shorter diagonal; each triangle keeps its label pair."""
    q = [np.ascontiguousarray(quads[:, k]) for k in range(4)]
    d02, d13 = np.zeros(len(quads)), np.zeros(len(quads))
    for column in np.ascontiguousarray(np.asarray(points, np.float64).T):  # 1-D gathers: fast
        d02 += (column[q[0]] - column[q[2]]) ** 2
        d13 += (column[q[1]] - column[q[3]]) ** 2
    alt = d02 > d13  # (0, 1, 2) and (0, 2, 3), or else (0, 1, 3) and (1, 2, 3)
    m = len(quads)
    out = np.empty((2 * m, 3), np.uint32)
    out[:m, 0], out[:m, 1], out[:m, 2] = q[0], q[1], np.where(alt, q[3], q[2])
    out[m:, 0], out[m:, 1], out[m:, 2] = np.where(alt, q[1], q[0]), q[2], q[3]
    return out, np.concatenate([pairs, pairs])


def split_by_label(
    vertices: np.ndarray, triangles: np.ndarray, pairs: np.ndarray, labels: Iterable[int]
) -> dict[int, Mesh]:
    """Each label's faces (flipped where it is the second label of the pair), re-indexed."""
    wanted = np.array(sorted(set(labels)), dtype=np.int64)
    m = len(triangles)
    sides = np.ascontiguousarray(pairs.T).ravel()  # first labels, then second labels
    slot = _slots(sides, wanted)  # index among wanted, len(wanted) for the others
    order = np.argsort(slot, kind="stable")  # a radix sort for 16-bit slots: linear
    bounds = np.searchsorted(slot[order], np.arange(len(wanted) + 1))
    mark = np.zeros(len(vertices), bool)  # the vertices one label's faces use
    remap = np.zeros(len(vertices), np.uint32)  # vertex -> its index in that label's mesh
    corners_of = np.ascontiguousarray(triangles.T)  # 1-D gathers per corner: fast
    coords = np.ascontiguousarray(vertices.T)
    meshes: dict[int, Mesh] = {}
    for n, label in enumerate(wanted):
        lo, hi = bounds[n], bounds[n + 1]
        if hi <= lo:
            continue
        index = order[lo:hi]
        second = index >= m  # the label is the pair's second: its face turned around
        face = np.where(second, index - m, index)
        c0, c1, c2 = (c[face] for c in corners_of)
        corners = (np.where(second, c2, c0), c1, np.where(second, c0, c2))
        first = min(int(c.min()) for c in corners)
        last = max(int(c.max()) for c in corners) + 1
        for c in corners:
            mark[c] = True
        used = np.flatnonzero(mark[first:last]) + first  # sorted, as np.unique gives them
        mark[used] = False
        remap[used] = np.arange(len(used), dtype=np.uint32)
        tris = np.empty((len(face), 3), np.uint32)
        for k, c in enumerate(corners):
            tris[:, k] = remap[c]
        verts = np.empty((len(used), 3), vertices.dtype)
        for axis in range(3):
            verts[:, axis] = coords[axis][used]
        meshes[int(label)] = Mesh(verts, tris)
    return meshes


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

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
        v = self.vertices.astype(np.float64)
        t = self.triangles
        face = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        normals = np.zeros_like(v)
        for corner in range(3):
            for axis in range(3):
                normals[:, axis] += np.bincount(t[:, corner], face[:, axis], minlength=len(v))
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return (normals / np.where(length > 0, length, 1.0)).astype(np.float32)


def present_labels(labels: np.ndarray) -> np.ndarray:
    """The non-zero values of a label array, sorted (a bincount for 8- and 16-bit types)."""
    flat = np.ravel(labels, order="K")
    if flat.dtype.itemsize <= 2:
        offset = -int(np.iinfo(flat.dtype).min)
        counts = np.zeros(1 << (8 * flat.dtype.itemsize), np.int64)
        for start in range(0, flat.size, 1 << 22):  # chunks keep bincount's copy small
            counts += np.bincount(
                flat[start : start + (1 << 22)].astype(np.int64) + offset, minlength=counts.size
            )
        values = np.flatnonzero(counts) - offset
    else:
        values = np.unique(flat)
    return values[values != 0]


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
    p = points.astype(np.float64)
    d02 = np.einsum("ij,ij->i", p[quads[:, 0]] - p[quads[:, 2]], p[quads[:, 0]] - p[quads[:, 2]])
    d13 = np.einsum("ij,ij->i", p[quads[:, 1]] - p[quads[:, 3]], p[quads[:, 1]] - p[quads[:, 3]])
    use02 = d02 <= d13
    a = np.where(use02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
    b = np.where(use02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
    return np.concatenate([a, b]).astype(np.uint32), np.concatenate([pairs, pairs])


def split_by_label(
    vertices: np.ndarray, triangles: np.ndarray, pairs: np.ndarray, labels: Iterable[int]
) -> dict[int, Mesh]:
    """Each label's faces (flipped where it is the second label of the pair), re-indexed."""
    wanted = np.array(sorted(set(labels)), dtype=np.int64)
    side = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64)
    faces = np.concatenate([triangles, triangles[:, ::-1]])
    keep = np.isin(side, wanted)
    side, faces = side[keep], faces[keep]
    order = np.argsort(side, kind="stable")
    side, faces = side[order], faces[order]
    starts = np.searchsorted(side, wanted)
    ends = np.searchsorted(side, wanted, side="right")
    meshes: dict[int, Mesh] = {}
    for label, lo, hi in zip(wanted, starts, ends, strict=True):
        if hi <= lo:
            continue
        used, inverse = np.unique(faces[lo:hi], return_inverse=True)
        tris = inverse.reshape(-1, 3).astype(np.uint32)
        meshes[int(label)] = Mesh(np.ascontiguousarray(vertices[used]), tris)
    return meshes

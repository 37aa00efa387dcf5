"""Per-structure surface meshes from a label field, with boundaries neighbours share exactly.

One pass of VTK's ``vtkSurfaceNets3D`` over every label gives one quad mesh of all interfaces
(of a chunked field, OME-Zarr or BrainGlobe version 3: slab by slab, welded into the same mesh
by :mod:`.chunked`): each face lies between two labels (``BoundaryLabels``: the first is on the
side its normal points away from, 0 is the background). Smoothing runs once on that whole mesh
(windowed sinc on the quads, non-manifold junctions included), so a vertex two structures share
moves once and their surfaces stay welded: no gaps, no overlaps. Each structure's mesh is then
its faces (flipped where it is the second label), triangulated, re-indexed and placed in world
mm by the field's (right-handed) index-to-world matrix, so normals point outward whatever the
file's handedness.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import ArgumentError
from ..labelfield import LabelField, present_labels
from . import split as mesh_split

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
    normals: np.ndarray | None = None  # (N, 3) float32 unit vertex normals, where known

    @property
    def triangle_count(self) -> int:
        """Number of triangles."""
        return len(self.triangles)

    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals (N, 3) float32 (the ones given, if any)."""
        if self.normals is not None:
            return self.normals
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
    labels: Iterable[int] | None,
    *,
    smoothing: int = DEFAULT_MESH_SMOOTHING,
    decimate: float | None = None,
    progress: Callable[[str], None] = lambda step: None,
) -> dict[int, Mesh]:
    """One closed, outward-facing mesh in world mm for each of ``labels`` (None: every label)
    present in ``field``, in memory or chunked (:class:`~..grids.chunked.ChunkedLabels`: read
    once, a slab of chunks at a time, with the same result).

    ``field`` must be right-handed (:meth:`LabelField.right_handed`). ``decimate`` keeps about
    that fraction of the triangles of every shared interface, with interface borders (the
    junctions between three structures) kept, so neighbours stay welded.
    """
    from . import surface_nets

    check_mesh_options(smoothing, decimate)
    wanted = None if labels is None else sorted({int(v) for v in labels})
    points, quads, pairs = _interfaces(field, wanted, progress)
    if smoothing:
        progress("smoothing")
    points = surface_nets.smooth(points, quads, smoothing, PASS_BAND)
    faces, face_pairs = quads, pairs
    if decimate is not None and decimate < 1.0:
        progress("decimating")
        points, faces, face_pairs = surface_nets.decimate(
            points,
            mesh_split.split_quads(points, quads, field.index_to_world()),
            np.concatenate([pairs, pairs]),
            decimate,
        )
    progress("placing")
    if wanted is None:
        wanted = np.unique(pairs[pairs != 0]).tolist()
    placed = mesh_split.structure_meshes(points, faces, face_pairs, wanted, field.index_to_world())
    return {label: Mesh(*arrays) for label, arrays in placed.items()}


def _interfaces(
    field: LabelField, wanted: list[int] | None, progress: Callable[[str], None]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unsmoothed shared mesh of ``wanted`` labels (None: all) of an in-memory or a
    chunked field: points in index space, quads and their label pairs."""
    from ..grids.chunked import ChunkedLabels

    if wanted is not None and not wanted:  # VTK given no labels would choose its own
        return np.zeros((0, 3), np.float32), np.zeros((0, 4), np.int64), np.zeros((0, 2), np.int64)
    if isinstance(field.labels, ChunkedLabels):
        from .chunked import chunked_surfaces

        return chunked_surfaces(field.labels, wanted, progress)
    from . import surface_nets

    progress("surface nets")
    if wanted is None:
        wanted = present_labels(field.labels).tolist()
    return surface_nets.label_surfaces(field.labels, wanted)

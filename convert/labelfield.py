"""The in-memory label field every reader produces, with its index-to-world geometry."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np


def present_labels(labels: np.ndarray) -> np.ndarray:
    """The non-zero values of a label array, sorted, on two threads (numpy's scatters and
    sorts release the GIL): a table of seen values for 8- and 16-bit types; for wider ones,
    only the values where a run of equal voxels starts are sorted (label fields come in runs)."""
    flat = np.ravel(labels, order="K")
    step = 1 << 22
    workers = 2 if flat.size > step else 1  # no threads for small arrays
    if flat.dtype.kind in "iub" and flat.dtype.itemsize <= 2:
        unsigned = flat.view(np.uint8 if flat.dtype.itemsize == 1 else np.uint16)

        def seen(start: int) -> np.ndarray:
            table = np.zeros(1 << (8 * flat.dtype.itemsize), bool)
            table[unsigned[start : start + step]] = True
            return table

        with ThreadPoolExecutor(workers) as pool:
            tables = list(pool.map(seen, range(0, unsigned.size, step)))
        found = np.logical_or.reduce(tables) if tables else np.zeros(1, bool)
        values = np.flatnonzero(found).astype(unsigned.dtype).view(flat.dtype).astype(np.int64)
        values = np.sort(values)
    else:

        def distinct(start: int) -> np.ndarray:
            part = flat[start : start + step]
            starts = np.flatnonzero(part[1:] != part[:-1]) + 1
            return np.unique(np.concatenate([part[:1], part[starts]]))

        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(distinct, range(0, flat.size, step)))
        values = np.unique(np.concatenate(parts)) if parts else flat[:0]
    return values[values != 0]


@dataclass
class Segment:
    """A name and optional sRGB colour (0..1) that the image file itself gives a label.

    Atlases with a hierarchy (BrainGlobe) also give an acronym, the parent's label and the
    path of labels from the root down to this one (``id_path[-1]`` is the label itself).
    """

    name: str
    color: tuple[float, float, float] | None = None
    acronym: str | None = None
    parent: int | None = None
    id_path: tuple[int, ...] | None = None


@dataclass
class LabelField:
    """A 3D integer label image and the geometry that places its voxels in world mm.

    ``labels[i, j, k]`` is the voxel with index (i, j, k): i runs fastest in the file (x), k
    slowest (z). The array is usually a Fortran-ordered view of the file's buffer. A voxel
    centre's world position is ``origin + direction @ (spacing * (i, j, k))``; the columns of
    ``direction`` are the world directions of the index axes.

    ``labels`` may also be a :class:`~.chunked.ChunkedLabels` (an array on disk read chunk by
    chunk, OME-Zarr): it has ``shape`` and ``dtype`` and is grouped by
    :func:`~.chunked.group_chunked`.
    """

    labels: np.ndarray
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    direction: np.ndarray
    space: str = "unknown"
    source: Path | None = None
    segments: dict[int, Segment] = field(default_factory=dict)
    #: What the reader chose and wants said (a pyramid level, a unit), one line each.
    notes: list[str] = field(default_factory=list)
    #: Which index axis :meth:`right_handed` reversed (None: the file's own index order).
    reversed_axis: int | None = None
    #: The file's own index-to-world matrix, where :meth:`right_handed` changed it.
    file_index_to_world: np.ndarray | None = None
    #: The hemisphere map indexed like ``labels``, "symmetric" or None (see
    #: :mod:`.grids.hemispheres`).
    hemispheres: object = None

    @property
    def dims(self) -> tuple[int, int, int]:
        """Voxel counts along i, j, k."""
        return tuple(int(n) for n in self.labels.shape)  # type: ignore[return-value]

    def index_to_world(self) -> np.ndarray:
        """The 4x4 column-vector matrix taking (i, j, k, 1) to world (x, y, z, 1) in mm."""
        m = np.eye(4)
        m[:3, :3] = np.asarray(self.direction, dtype=float) @ np.diag(self.spacing)
        m[:3, 3] = self.origin
        return m

    def world_of(self, ijk: np.ndarray) -> np.ndarray:
        """World positions (N, 3) of voxel centres given as index triples (N, 3)."""
        ijk = np.asarray(ijk, dtype=float).reshape(-1, 3)
        m = self.index_to_world()
        return ijk @ m[:3, :3].T + m[:3, 3]

    def is_mirrored(self) -> bool:
        """True where the index-to-world matrix mirrors (negative determinant)."""
        return bool(np.linalg.det(np.asarray(self.direction, dtype=float)) < 0)

    def right_handed(self) -> LabelField:
        """The same voxels in the same world places, indexed by a right-handed frame.

        Most NIfTI files (LAS, LIA orders) and FreeSurfer volumes are stored mirrored, and
        Cycles renders a grid whose own transform mirrors almost empty. Here index axis 0 is
        reversed: the data is a reversed view (no copy), the axis' direction is negated and the
        origin moves to the old last voxel, so every voxel keeps its world position exactly.
        A field that is already right-handed is returned unchanged.
        """
        if not self.is_mirrored():
            return self
        axis = 0
        direction = np.array(self.direction, dtype=float)
        step = direction[:, axis] * self.spacing[axis]
        origin = np.asarray(self.origin, dtype=float) + step * (self.dims[axis] - 1)
        direction[:, axis] *= -1.0
        if isinstance(self.labels, np.ndarray):
            index = [slice(None)] * 3
            index[axis] = slice(None, None, -1)
            labels = self.labels[tuple(index)]
        else:
            labels = self.labels.reversed(axis)
        hemispheres = self.hemispheres
        if isinstance(hemispheres, np.ndarray):
            hemispheres = np.flip(hemispheres, axis)
        return replace(
            self,
            labels=labels,
            hemispheres=hemispheres,
            origin=(float(origin[0]), float(origin[1]), float(origin[2])),
            direction=direction,
            reversed_axis=axis,
            file_index_to_world=self.index_to_world(),
        )

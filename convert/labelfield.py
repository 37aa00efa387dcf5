"""The in-memory label field every reader produces, with its index-to-world geometry."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SPACES = ("RAS", "LPS", "unknown")


@dataclass
class Segment:
    """A name and optional sRGB colour (0..1) that the image file itself gives a label."""

    name: str
    color: tuple[float, float, float] | None = None


@dataclass
class LabelField:
    """A 3D integer label image and the geometry that places its voxels in world mm.

    ``labels[i, j, k]`` is the voxel with index (i, j, k): i runs fastest in the file (x), k
    slowest (z). The array is usually a Fortran-ordered view of the file's buffer. A voxel
    centre's world position is ``origin + direction @ (spacing * (i, j, k))``; the columns of
    ``direction`` are the world directions of the index axes.
    """

    labels: np.ndarray
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    direction: np.ndarray
    space: str = "unknown"
    source: Path | None = None
    segments: dict[int, Segment] = field(default_factory=dict)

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

"""Each structure of a label field over time, followed through the time points: what every
time point gave it, and its one entry in atlas.json.

A structure's entry covers every time point, so that a camera framing it stays steady:
``bbox_world`` is the box around all of its boxes, ``occupancy`` the cells of an 8^3 grid over
that box which some time point's occupied cells overlap (:func:`union_occupancy`),
``voxel_count`` the largest of its counts; ``time_points`` lists where it has voxels and
``file_bytes_series`` the size of every time point's file, the empty ones included.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field

import numpy as np

from ..grids.density import OCCUPANCY_CELLS
from ..manifest import Structure

#: A cell edge touching another within this share of a cell does not overlap it.
_EDGE = 1e-9
#: Bytes of an occupancy's packed bits.
_PACKED = OCCUPANCY_CELLS**3 // 8


@dataclass
class Seen:
    """What one time point gave a structure (its grids as written)."""

    count: int
    bbox_world: list[list[float]]
    occupancy: str | None
    file_bytes: int
    grids: list[str]


@dataclass
class Track:
    """One structure through the time points: name and colour (fixed at its first), what each
    time point with voxels gave it (kept compact: about 140 bytes a time point), every time
    point's file size and mesh."""

    label: int
    name: str
    color: tuple[float, float, float]
    grids: list[str] = field(default_factory=list)
    #: The time points with voxels, their voxel counts, boxes (6 numbers each: lo, hi) and
    #: occupancies (the packed bits, :data:`_PACKED` bytes each).
    times: array = field(default_factory=lambda: array("q"))
    counts: array = field(default_factory=lambda: array("q"))
    boxes: array = field(default_factory=lambda: array("d"))
    cells: bytearray = field(default_factory=bytearray)
    #: Every time point's grid file size (-1: not written yet; those without voxels get theirs
    #: at the end, :meth:`missing`).
    file_bytes: array = field(default_factory=lambda: array("q"))
    #: The mesh file and triangle count of each time point with voxels (``--meshes``).
    meshes: dict[int, tuple[str, int]] = field(default_factory=dict)

    def add(self, t: int, seen: Seen) -> None:
        """Record time point ``t``'s grids."""
        self.grids = self.grids or list(seen.grids)
        self.times.append(t)
        self.counts.append(seen.count)
        self.boxes.extend(seen.bbox_world[0] + seen.bbox_world[1])
        self.cells += bytes.fromhex(seen.occupancy) if seen.occupancy else bytes(_PACKED)
        self.wrote(t, seen.file_bytes)

    def wrote(self, t: int, size: int) -> None:
        """Record the size of time point ``t``'s file."""
        if len(self.file_bytes) <= t:
            self.file_bytes.extend([-1] * (t + 1 - len(self.file_bytes)))
        self.file_bytes[t] = size

    def missing(self, count: int) -> list[int]:
        """The time points of ``count`` without a file yet (those without voxels)."""
        return [t for t in range(count) if t >= len(self.file_bytes) or self.file_bytes[t] < 0]

    def structure(self, file: str, count: int) -> Structure:
        """Its atlas.json entry over ``count`` time points; ``file`` is time point 0's."""
        boxes = np.frombuffer(self.boxes, np.float64).reshape(-1, 2, 3)
        box, occupancy = _union(
            boxes, np.frombuffer(bytes(self.cells), np.uint8).reshape(-1, _PACKED)
        )
        entry = Structure(
            self.label, self.name, [float(c) for c in self.color], file, max(self.counts), box,
            occupancy=occupancy, file_bytes=self.file_bytes[0],
        )  # fmt: skip
        entry.grids = list(self.grids)
        entry.time_points = list(self.times)
        entry.file_bytes_series = list(self.file_bytes[:count])
        if self.meshes:
            series = [self.meshes[t][0] if t in self.meshes else None for t in range(count)]
            entry.mesh_file_series = series
            entry.mesh_file = next(f for f in series if f is not None)
            entry.triangle_count = max(n for _, n in self.meshes.values())
        return entry


def union_occupancy(
    boxes: list[list[list[float]]], occupancies: list[str | None]
) -> tuple[list[list[float]], str | None]:
    """The box around ``boxes`` and its occupancy (hex of packed bits, as
    :func:`..grids.density.occupancy_bits`): the cells of an ``OCCUPANCY_CELLS``^3 grid over
    the box that one of the boxes' occupied cells overlaps (None where one box has none).

    Each box's occupied cell is a world box; a cell of the union grid is set where one of them
    overlaps it by more than an edge. A box's cells are at most as large as the union's, so each
    overlaps at most two union cells per axis; the union of a single box is that box's own."""
    if any(o is None for o in occupancies):
        lo = np.min([b[0] for b in boxes], axis=0).tolist()
        return [lo, np.max([b[1] for b in boxes], axis=0).tolist()], None
    packed = np.array([np.frombuffer(bytes.fromhex(str(o)), np.uint8) for o in occupancies])
    return _union(np.asarray(boxes, np.float64).reshape(-1, 2, 3), packed)


def _union(boxes: np.ndarray, packed: np.ndarray) -> tuple[list[list[float]], str]:
    """:func:`union_occupancy` of boxes (K, 2, 3) and packed occupancies (K, bytes)."""
    lo, hi = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
    box = [lo.tolist(), hi.tolist()]
    if len(boxes) == 1:
        return box, packed[0].tobytes().hex()
    n = OCCUPANCY_CELLS
    which, cells = np.nonzero(np.unpackbits(packed, axis=1)[:, : n**3])
    abc = np.stack([cells % n, cells // n % n, cells // (n * n)], axis=1)
    own_lo = boxes[which, 0]
    own_cell = np.maximum(boxes[which, 1] - own_lo, 1e-12) / n
    cell_lo = own_lo + abc * own_cell
    scale = n / np.maximum(hi - lo, 1e-12)
    first = np.clip(np.floor((cell_lo - lo) * scale + _EDGE), 0, n - 1).astype(np.int64)
    last = np.ceil((cell_lo + own_cell - lo) * scale - _EDGE).astype(np.int64) - 1
    last = np.clip(np.maximum(last, first), 0, n - 1)
    bits = np.zeros(n**3, bool)
    for d in np.ndindex(*(int(w) + 1 for w in (last - first).max(axis=0))):
        take = np.all(np.asarray(d) <= last - first, axis=1)
        a, b, c = (first[take] + np.asarray(d)).T
        bits[a + n * b + n * n * c] = True
    return box, np.packbits(bits).tobytes().hex()

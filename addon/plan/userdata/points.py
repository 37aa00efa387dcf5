"""Every point file of a job as one layer of spheres: positions, exact colours, radii, groups
and their legend entries.

A group is a name that the points of one or more files share (a ``group`` column, else the
file's name); groups are coloured from the stable palette (:mod:`.palette`) in the order they
first appear, the files taken in the order given. A point's own ``#rrggbb`` overrides its
group's colour. Points without a radius get the job's ``point_radius`` or, without one, the
atlas's default: :data:`DEFAULT_RADIUS_FRACTION` of its bounding box's diagonal
(:func:`default_point_radius`; 0.25 mm for the sample, whose box is 100 mm across: a sphere
about 4 px across in an 800 px picture of the whole atlas).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .palette import LegendEntry, palette8
from .point_files import read_point_file

__all__ = [
    "DEFAULT_RADIUS_FRACTION",
    "PointLayer",
    "default_point_radius",
    "point_layer",
]

#: A point's default radius, as a fraction of the diagonal of the atlas's bounding box.
DEFAULT_RADIUS_FRACTION = 1.0 / 400.0


@dataclass(frozen=True)
class PointLayer:
    """The points of several files together, each with its colour resolved."""

    files: tuple[Path, ...]
    xyz: np.ndarray  # (N, 3) float64, atlas world mm
    color: np.ndarray  # (N, 3) uint8, sRGB
    radius: np.ndarray  # (N,) float64 mm, NaN where the default applies
    groups: tuple[str, ...]  # in order of first appearance
    group_of: np.ndarray  # (N,) int32 into groups

    def __len__(self) -> int:
        return len(self.xyz)

    def radii(self, default_mm: float) -> np.ndarray:
        """Every point's radius in mm, ``default_mm`` where its file gave none."""
        return np.where(np.isnan(self.radius), float(default_mm), self.radius)

    def legend(self) -> list[LegendEntry]:
        """One entry per group and colour it is drawn in, in order of first appearance: a
        group whose points all have the group's colour (or one colour of their own) is one
        entry; a group of points coloured several ways is one entry per colour."""
        if not len(self):
            return []
        code = self.group_of.astype(np.int64) << 24 | _packed(self.color)
        _, first = np.unique(code, return_index=True)
        entries = []
        for i in sorted(first.tolist()):
            rgb = tuple(int(c) for c in self.color[i])
            entries.append(LegendEntry(self.groups[self.group_of[i]], rgb, "points"))  # type: ignore[arg-type]
        return entries


def _packed(color: np.ndarray) -> np.ndarray:
    c = color.astype(np.int64)
    return c[:, 0] << 16 | c[:, 1] << 8 | c[:, 2]


def point_layer(paths: Sequence[Path], first_color: int = 0) -> PointLayer:
    """The points of ``paths`` (read and checked: InputError, one line), groups coloured from
    the palette's colour ``first_color`` on."""
    files = [read_point_file(Path(p)) for p in paths]
    groups: dict[str, int] = {}
    for f in files:
        for name in f.group_names:
            groups.setdefault(name, len(groups))
    palette = palette8(first_color + len(groups))[first_color:]
    table = np.asarray(palette, np.uint8).reshape(-1, 3)
    parts_xyz, parts_group, parts_color, parts_radius = [], [], [], []
    for f in files:
        remap = np.asarray([groups[name] for name in f.group_names], np.int32)
        group_of = remap[f.group_index]
        color = table[group_of]
        if f.colors is not None:
            own = f.colors[:, 0] >= 0
            color = np.where(own[:, None], f.colors.astype(np.uint8), color)
        parts_xyz.append(f.xyz)
        parts_group.append(group_of)
        parts_color.append(color)
        parts_radius.append(f.radius if f.radius is not None else np.full(len(f), np.nan))
    return PointLayer(
        files=tuple(Path(p) for p in paths),
        xyz=np.concatenate(parts_xyz) if files else np.zeros((0, 3)),
        color=np.concatenate(parts_color) if files else np.zeros((0, 3), np.uint8),
        radius=np.concatenate(parts_radius) if files else np.zeros(0),
        groups=tuple(groups),
        group_of=np.concatenate(parts_group) if files else np.zeros(0, np.int32),
    )


def default_point_radius(lo: Sequence[float], hi: Sequence[float]) -> float:
    """The default radius (mm) of points in an atlas whose bounding box is ``lo``..``hi``:
    :data:`DEFAULT_RADIUS_FRACTION` of its diagonal."""
    return float(np.linalg.norm(np.subtract(hi, lo))) * DEFAULT_RADIUS_FRACTION

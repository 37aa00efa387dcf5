"""One time point of a series on disk: its structures' grids, in files named for the time
point (``structures/<label>_<safe_name>_<tttt>.vdb``), and the empty grids that keep a
structure's sequence without gaps where it has no voxels.

As for a 3D field (pipeline.py), each structure's crop and smoothing run in worker threads,
largest first, within a bounded window, and OpenVDB objects are made and freed on the calling
thread only. Each grid's metadata is a 3D conversion's plus ``time_point``.
"""

from __future__ import annotations

from collections.abc import Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..grids.density import LabelVoxels, finish_grid
from ..grids.levelset import band_background
from ..grids.structures import smoothed_in_order, structure_grids
from ..labelfield import LabelField
from ..manifest import GRID_NAME, LEVEL_SET_NAME, STRUCTURES_DIR, time_suffix
from ..tables.structures import Named, safe_name
from ..vdb import openvdb
from .tracks import Seen

if TYPE_CHECKING:
    from ..pipeline import ConvertOptions


def structure_file(label: int, name: str, t: int) -> str:
    """A structure's grid file at time point ``t``, relative to the atlas folder."""
    return f"{STRUCTURES_DIR}/{label}_{safe_name(name)}{time_suffix(t)}.vdb"


def metadata(label: int, name: str, color, source: str, count: int, t: int) -> dict[str, object]:
    """The metadata of a structure's grids at time point ``t``."""
    return {
        "label": label,
        "structure_name": name,
        "color": tuple(float(c) for c in color),
        "source": source,
        "voxel_count": count,
        "time_point": t,
    }


def write_time_point(
    field_: LabelField,
    t: int,
    stream: Iterator[LabelVoxels],
    named: dict[int, Named],
    folder: Path,
    options: ConvertOptions,
) -> Generator[str, None, dict[int, Seen]]:
    """Write the grids of every structure ``stream`` hands over (``field_`` right-handed,
    ``named`` naming each label), yielding each one's name once written; returns what each
    structure got."""
    m = field_.index_to_world()
    source = field_.source.name if field_.source else ""
    seen: dict[int, Seen] = {}
    for g, block, surface in smoothed_in_order(stream, field_.dims, m, options.smooth,
                                               options.level_set):  # fmt: skip
        name, color = named[g.label]
        meta = metadata(g.label, name, color, source, g.count, t)
        grids = structure_grids(block, surface, m, meta, options.half)
        path = folder / structure_file(g.label, name, t)
        openvdb().write(str(path), grids=grids)
        names = [grid.name for grid in grids]
        seen[g.label] = Seen(g.count, block.bbox_world, block.occupancy, path.stat().st_size, names)
        yield name
    return seen


def write_empty(
    folder: Path,
    label: int,
    named: Named,
    t: int,
    m: np.ndarray,
    options: ConvertOptions,
    source: str,
) -> int:
    """Write a structure's grids at a time point where it has no voxels: the same grid names,
    classes and transform, no active voxel (a level set all outside); returns the file size."""
    vdb = openvdb()
    name, color = named
    meta = metadata(label, name, color, source, 0, t)
    fog = vdb.FloatGrid()
    grids = [finish_grid(fog, vdb.GridClass.FOG_VOLUME, m, meta, options.half, GRID_NAME)]
    if options.level_set:
        band = vdb.FloatGrid(band_background(m))
        grids.append(
            finish_grid(band, vdb.GridClass.LEVEL_SET, m, meta, options.half, LEVEL_SET_NAME)
        )
    path = folder / structure_file(label, name, t)
    vdb.write(str(path), grids=grids)
    return path.stat().st_size

"""Label fields over time as plain data: which time point each frame of a job shows, and the
file of a structure at a time point.

A converted series (``convert`` of a 4D NIfTI, an OME-Zarr image with a ``t`` axis, or a
numbered file series) keeps each structure's grids as ``NAME_0000.vdb``, ``NAME_0001.vdb``, ...
(:func:`...convert.manifest.time_point_file`; the numbering Blender's volume sequences read)
and atlas.json lists the time points
(``time_points``: their times in ``time_unit``). A job on a series renders one frame per time
point (``frames_per_time_point`` frames each), unless ``time`` picks one or ``time_path`` keys
time points to frames (linear between its keys: a turntable can turn while the cells move).
Frame i's time point is a pure function of the job and i. No bpy.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

from ...convert.errors import ArgumentError

__all__ = ["check_series", "time_point_of"]


def time_point_of(job: Any, frame: int) -> int | None:
    """The time point frame ``frame`` of ``job`` shows (None: the job's atlas is no series)."""
    n = getattr(job, "series_length", 0)
    if not n:
        return None
    if job.time is not None:
        return int(job.time)
    if job.time_path:
        keys = job.time_path
        if frame <= keys[0].frame:
            return keys[0].time
        for a, b in itertools.pairwise(keys):
            if frame <= b.frame:
                t = a.time + (b.time - a.time) * (frame - a.frame) / (b.frame - a.frame)
                return min(n - 1, math.floor(t + 1e-9))
        return keys[-1].time
    return min(n - 1, frame // (job.frames_per_time_point or 1))


def check_series(job: Any, where: str) -> None:
    """Refuse (one line) time options a job cannot use: on an atlas that is no series, a time
    point out of range, frames per time point below 1, ``time`` with ``time_path``."""
    n = getattr(job, "series_length", 0)
    asked = [name for name in ("time", "frames_per_time_point") if getattr(job, name) is not None]
    if job.time_path:
        asked.append("time_path")
    if not asked:
        return
    option = "--" + asked[0].replace("_", "-")
    if not n:
        raise ArgumentError(f"{where}: {option} needs a series (a label field over time); "
                            f"{job.source.name} has one time point")  # fmt: skip
    if job.time is not None and job.time_path:
        raise ArgumentError(f"{where}: --time picks one time point; time_path keys several")
    if job.frames_per_time_point is not None and job.frames_per_time_point < 1:
        raise ArgumentError(f"{where}: frames_per_time_point must be at least 1")
    points = [job.time] if job.time is not None else [k.time for k in job.time_path]
    for t in points:
        if not 0 <= t < n:
            raise ArgumentError(f"{where}: time point {t} is not one of the series' 0..{n - 1}")

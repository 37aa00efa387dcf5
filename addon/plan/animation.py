"""Animated render jobs as plain data: keyframes, their smooth interpolation, their checks.

A ``[[render]]`` table animates over ``frames`` images with keyframe lists (each key a table
with a ``frame`` number, 0-based):

* ``camera_path``: VTK cameras (``position``, ``focal_point``, ``view_up``, ``view_angle``);
* ``clip_plane_path``: one clip plane (``plane = [OX, OY, OZ, NX, NY, NZ]``) added to the job's
  fixed ``clip_plane`` list, its origin and normal moving between the keys;
* ``clip_box_path``: the clip box (``box = [XMIN, XMAX, ...]``) moving between the keys;
* ``structure_keys``: per structure selector (``structure = "left_*"``) an ``opacity``
  (interpolated) and/or ``visible`` (held from its key to the next one).

Numbers interpolate along a cubic Hermite spline through the keys with Catmull-Rom tangents
inside and flat tangents at the first and last key (ease in and out; two keys give the
smoothstep curve); before the first key and after the last the end values hold. Everything
here is a pure function of the keys and the frame number, so any process renders any frame
identically. No bpy; :mod:`.frames` turns a job and a frame number into a still job, and
:mod:`.checks` checks an animated job as a whole.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...convert.errors import ArgumentError
from .numbers import is_number, vector

__all__ = [
    "ANIMATION_KEYS",
    "CameraKey",
    "ClipKey",
    "StructureKey",
    "TimeKey",
    "frame_count",
    "interpolate",
    "is_animated",
    "parse_keys",
    "structure_values",
]


@dataclass(frozen=True)
class CameraKey:
    """A keyframed VTK camera (atlas mm; the view angle is vertical, in degrees)."""

    frame: int
    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    view_angle: float = 30.0


@dataclass(frozen=True)
class ClipKey:
    """A keyframed clip plane (origin, normal) or clip box (XMIN, XMAX, ..., ZMAX)."""

    frame: int
    values: tuple[float, ...]


@dataclass(frozen=True)
class StructureKey:
    """A keyframed opacity and/or visibility of the structures a selector selects."""

    structure: str
    frame: int
    opacity: float | None = None
    visible: bool | None = None


@dataclass(frozen=True)
class TimeKey:
    """A keyframed time point of a series (its index, from 0): between keys it moves
    linearly, each frame showing the time point it has reached (see :mod:`.series`)."""

    frame: int
    time: int


#: The keyframe keys of a job and what each key table holds besides ``frame``.
ANIMATION_KEYS: dict[str, tuple[str, ...]] = {
    "camera_path": ("position", "focal_point", "view_up", "view_angle"),
    "clip_plane_path": ("plane",),
    "clip_box_path": ("box",),
    "structure_keys": ("structure", "opacity", "visible"),
    "time_path": ("time",),
}


def parse_keys(key: str, value: Any, where: str) -> tuple[Any, ...]:
    """The keyframes of ``key`` (one of :data:`ANIMATION_KEYS`) from TOML tables, in frame
    order (structure keys in the order given); ArgumentError for anything else (unknown
    names, values of the wrong kind, two keys on one frame)."""
    if not isinstance(value, list | tuple) or not all(isinstance(k, dict) for k in value):
        raise ArgumentError(f"{where}: {key} must be a list of tables with a frame each")
    if not value:
        raise ArgumentError(f"{where}: {key} has no keys")
    out = [_parse_key(key, dict(k), f"{where}: {key}[{n}]") for n, k in enumerate(value)]
    groups: dict[str, list[int]] = {}
    for k in out:
        groups.setdefault(getattr(k, "structure", ""), []).append(k.frame)
    for name, frames in groups.items():
        if len(set(frames)) != len(frames):
            which = f" of {name!r}" if name else ""
            raise ArgumentError(f"{where}: {key} has two keys{which} on one frame")
    if key == "structure_keys":  # the selectors' order is the user's: later ones win
        return tuple(out)
    return tuple(sorted(out, key=lambda k: k.frame))


def _parse_key(key: str, table: dict[str, Any], what: str) -> Any:
    unknown = sorted(set(table) - {"frame", *ANIMATION_KEYS[key]})
    if unknown:
        raise ArgumentError(f"{what}: unknown keys {unknown}")
    frame = table.get("frame")
    if not (isinstance(frame, int) and not isinstance(frame, bool) and frame >= 0):
        raise ArgumentError(f"{what}: frame must be a whole number >= 0, got {frame!r}")
    if key == "camera_path":
        for name in ("position", "focal_point"):
            if name not in table:
                raise ArgumentError(f"{what}: a camera key needs a {name}")
        angle = table.get("view_angle", 30.0)
        if not (is_number(angle) and 0.0 < angle < 180.0):
            raise ArgumentError(f"{what}: view_angle must be in (0, 180) degrees, got {angle!r}")
        return CameraKey(
            frame,
            vector(table["position"], 3, f"{what}: position"),
            vector(table["focal_point"], 3, f"{what}: focal_point"),
            vector(table.get("view_up", (0.0, 0.0, 1.0)), 3, f"{what}: view_up"),
            float(angle),
        )
    if key in ("clip_plane_path", "clip_box_path"):
        name = ANIMATION_KEYS[key][0]
        if name not in table:
            raise ArgumentError(f"{what}: a key needs its {name}")
        values = vector(table[name], 6, f"{what}: {name}")
        if name == "plane" and not any(values[3:]):
            raise ArgumentError(f"{what}: clip plane normal must not be zero")
        if name == "box" and not all(values[n] < values[n + 1] for n in (0, 2, 4)):
            raise ArgumentError(f"{what}: box needs XMIN < XMAX, YMIN < YMAX, ZMIN < ZMAX")
        return ClipKey(frame, values)
    if key == "time_path":
        time = table.get("time")
        if not (isinstance(time, int) and not isinstance(time, bool) and time >= 0):
            raise ArgumentError(f"{what}: time must be a time point (a whole number >= 0), "
                                f"got {time!r}")  # fmt: skip
        return TimeKey(frame, time)
    return _structure_key(table, frame, what)


def _structure_key(table: dict[str, Any], frame: int, what: str) -> StructureKey:
    selector = table.get("structure")
    if not isinstance(selector, str) or not selector.strip():
        raise ArgumentError(f"{what}: structure must name a label, name or glob")
    opacity, visible = table.get("opacity"), table.get("visible")
    if opacity is None and visible is None:
        raise ArgumentError(f"{what}: a structure key needs an opacity or visible")
    if opacity is not None and not (is_number(opacity) and 0.0 <= opacity <= 1.0):
        raise ArgumentError(f"{what}: opacity must be in 0..1, got {opacity!r}")
    if visible is not None and not isinstance(visible, bool):
        raise ArgumentError(f"{what}: visible must be true or false, got {visible!r}")
    return StructureKey(
        selector.strip(), frame, None if opacity is None else float(opacity), visible
    )


# ---------------------------------------------------------------------------- evaluation


def interpolate(frames: Sequence[int], values: Sequence[Sequence[float]], t: float) -> np.ndarray:
    """The value at frame ``t`` of the smooth curve through ``values`` at ``frames``.

    Cubic Hermite segments with Catmull-Rom tangents (for unevenly spaced keys) inside and zero
    tangents at the ends; constant before the first and after the last key.
    """
    f = np.asarray(frames, dtype=float)
    v = np.asarray(values, dtype=float)
    if len(f) == 1 or t <= f[0]:
        return v[0].copy()
    if t >= f[-1]:
        return v[-1].copy()
    k = int(np.searchsorted(f, t, side="right")) - 1
    h = f[k + 1] - f[k]
    s = (t - f[k]) / h

    def tangent(n: int) -> np.ndarray:  # d value / d frame
        if n == 0 or n == len(f) - 1:
            return np.zeros_like(v[0])
        return (v[n + 1] - v[n - 1]) / (f[n + 1] - f[n - 1])

    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * v[k] + h10 * h * tangent(k) + h01 * v[k + 1] + h11 * h * tangent(k + 1)


def structure_values(
    keys: Sequence[StructureKey], frame: int
) -> list[tuple[str, float | None, bool | None]]:
    """(selector, opacity, visible) at ``frame`` for each selector, in the order the
    selectors first appear; opacity interpolates, visibility holds from key to key."""
    order: list[str] = []
    for k in keys:
        if k.structure not in order:
            order.append(k.structure)
    out = []
    for name in order:
        mine = sorted((k for k in keys if k.structure == name), key=lambda k: k.frame)
        alpha_keys = [k for k in mine if k.opacity is not None]
        alpha = None
        if alpha_keys:
            value = interpolate([k.frame for k in alpha_keys], [[k.opacity] for k in alpha_keys],
                                frame)  # fmt: skip
            alpha = float(min(1.0, max(0.0, value[0])))
        shown = [k for k in mine if k.visible is not None]
        visible = None
        if shown:
            before = [k for k in shown if k.frame <= frame]
            visible = (before[-1] if before else shown[0]).visible
        out.append((name, alpha, visible))
    return out


def _whole_series(job: Any) -> bool:
    """A series rendered whole: no ``time`` chosen, frames from its time points."""
    return bool(getattr(job, "series_length", 0)) and getattr(job, "time", None) is None


def is_animated(job: Any) -> bool:
    """Whether the job writes numbered frames (a turntable, ``frames``, keyframes, or a
    series of time points rendered whole)."""
    keyed = any(getattr(job, k) for k in ANIMATION_KEYS)
    return bool(job.turntable or job.frames or keyed or _whole_series(job))


def frame_count(job: Any) -> int:
    """How many images the job writes: ``frames``, else the turntable's, else one past the
    last keyframe, else (a series) ``frames_per_time_point`` a time point, else 1 (a still)."""
    if job.frames:
        return job.frames
    if job.turntable:
        return job.turntable
    last = [k.frame for name in ANIMATION_KEYS for k in getattr(job, name)]
    if last:
        return max(last) + 1
    if _whole_series(job):
        return job.series_length * (job.frames_per_time_point or 1)
    return 1

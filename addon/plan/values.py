"""Render jobs from plain option values (the command line's, a TOML table's, the panel's), each
value checked for its kind, the job as a whole by :func:`.checks.check_job`.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError, InputError, LabelVolumesError
from .animation import ANIMATION_KEYS, parse_keys
from .checks import check_job
from .jobs import (
    COMPOSITINGS,
    DEVICES,
    LEGEND_PLACES,
    MAX_SIZE,
    OVERLAY_CORNERS,
    SHADINGS,
    TURNTABLE_AXIS_NAMES,
    VIEWS,
    RenderJob,
    parse_structure_spec,
)
from .looks import DISPLAY_MODES
from .numbers import is_number, is_whole, vector
from .presets import PRESET_NAMES
from .userdata.neurons import NEURON_COLORINGS

__all__ = ["KEYS", "all_at_once", "did_you_mean", "job_from_values", "job_problems"]


#: Every option a job takes and the kind of value it needs.
KEYS: dict[str, str] = {
    "source": "path", "output": "path", "colors": "path", "save_blend": "path",
    "size": "size", "samples": "int", "turntable": "int",
    "preset": "choice", "shading": "choice", "compositing": "choice", "view": "choice",
    "opacity": "float", "unit_distance": "float", "edge": "float", "camera_view_angle": "float",
    "structure": "structures", "clip_plane": "planes", "clip_box": "vec6",
    "clip_box_invert": "bool", "transparent": "bool",
    "camera_position": "vec3", "camera_focal_point": "vec3", "camera_view_up": "vec3",
    "background": "vec3",
}  # fmt: skip
#: Animation and movie keys (issue 12; see .animation).
KEYS.update({"frames": "int", "movie": "path", "fps": "float"})
KEYS.update(dict.fromkeys(ANIMATION_KEYS, "keys"))
#: Surfaces (issue 10): ``look = "surface"``, ``surface_opacity = 0.5``.
KEYS.update({"look": "choice", "surface_opacity": "float"})

_CHOICES: dict[str, tuple[str, ...]] = {
    "preset": PRESET_NAMES, "shading": SHADINGS, "compositing": COMPOSITINGS, "view": VIEWS,
}  # fmt: skip
_CHOICES["look"] = DISPLAY_MODES
KEYS["turntable_axis"] = "choice"
KEYS["device"] = "choice"
_CHOICES["device"] = DEVICES
_CHOICES["turntable_axis"] = TURNTABLE_AXIS_NAMES
#: Figures (issue 20): overlays and the camera's projection.
KEYS.update({"scale_bar": "scale_bar", "legend": "text", "axes": "bool", "svg": "bool"})
KEYS["annotate"] = "text"
KEYS["hemisphere"] = "choice"
#: Time series (issue 21): ``time = 3``, ``frames_per_time_point = 2``; ``time_path`` is an
#: animation key (see .animation).
KEYS.update({"time": "int", "frames_per_time_point": "int"})
_CHOICES["hemisphere"] = ("left", "right")
KEYS.update({"overlay_color": "color", "orthographic": "bool", "parallel_scale": "float"})
for _corner in ("scale_bar_corner", "legend_corner", "axes_corner"):
    KEYS[_corner] = "choice"
    _CHOICES[_corner] = OVERLAY_CORNERS
_CHOICES["legend_corner"] = LEGEND_PLACES
#: Your data in the atlas (issue 20; see .userdata): ``points = ["cells.csv"]``, ``neurons``.
KEYS.update({"points": "paths", "point_radius": "float", "neurons": "paths"})
KEYS.update({"neuron_scale": "float", "neuron_color": "choice"})
_CHOICES["neuron_color"] = NEURON_COLORINGS


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice closest to a misspelled ``word``, else ""."""
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def all_at_once(problems: list[LabelVolumesError]) -> LabelVolumesError:
    """One error listing ``problems`` (one line each): an ArgumentError (exit code 2) where
    any is one, else an InputError (exit code 1)."""
    lines = [str(p) for p in problems]
    text = lines[0] if len(lines) == 1 else f"{len(lines)} problems:\n  " + "\n  ".join(lines)
    bad_arguments = any(isinstance(p, ArgumentError) for p in problems)
    return ArgumentError(text) if bad_arguments else InputError(text)


def _vector(key: str, v: Any, n: int, where: str) -> tuple[float, ...]:
    name = f"--{key.replace('_', '-')}" if where == "command line" else key
    return vector(v, n, f"{where}: {name}")


def _path(key: str, v: Any, where: str, base_dir: Path) -> Path:
    """A file name as an absolute path (a relative one taken from ``base_dir``)."""
    if not isinstance(v, str | Path) or not str(v):
        raise ArgumentError(f"{where}: {key} must be a file name, got {v!r}")
    p = Path(v).expanduser()
    return Path(os.path.abspath(p if p.is_absolute() else base_dir / p))


def _value(key: str, v: Any, where: str, base_dir: Path) -> Any:
    """``v`` as the kind of value ``key`` takes; ArgumentError where it is of another kind."""
    kind = KEYS[key]
    if kind == "paths":  # a list of file names (or one)
        items = [v] if isinstance(v, str | Path) else v
        if not isinstance(items, list | tuple) or not items:
            raise ArgumentError(f"{where}: {key} must be a list of file names, got {v!r}")
        return [_path(key, p, where, base_dir) for p in items]
    if kind == "path":
        return _path(key, v, where, base_dir)
    if kind == "keys":
        return parse_keys(key, v, where)
    if kind == "bool":
        if not isinstance(v, bool):
            raise ArgumentError(f"{where}: {key} must be true or false, got {v!r}")
        return v
    if kind == "int":
        if not is_whole(v):
            raise ArgumentError(f"{where}: {key} must be a whole number, got {v!r}")
        return v
    if kind == "float":
        if not is_number(v):
            raise ArgumentError(f"{where}: {key} must be a number, got {v!r}")
        return float(v)
    if kind == "choice":
        if v not in _CHOICES[key]:
            raise ArgumentError(
                f"{where}: {key} must be one of {', '.join(_CHOICES[key])}, got {v!r}"
                + did_you_mean(str(v), _CHOICES[key])
            )
        return v
    if kind == "scale_bar":  # "auto" or a length in mm (the command line's text too)
        if v == "auto":
            return v
        try:
            mm = float(v)
        except (TypeError, ValueError):
            mm = float("nan")
        if isinstance(v, bool) or not mm > 0 or mm == float("inf"):
            raise ArgumentError(f"{where}: scale_bar must be a length in mm > 0 or 'auto', "
                                f"got {v!r}")  # fmt: skip
        return mm
    if kind == "text":
        if not isinstance(v, str) or not v.strip():
            raise ArgumentError(f"{where}: {key} must be a text, got {v!r}")
        return v.strip()
    if kind == "color":
        return _color(key, v, where)
    if kind == "size":
        if not (isinstance(v, list | tuple) and len(v) == 2 and all(is_whole(x) for x in v)):
            raise ArgumentError(f"{where}: size must be two whole numbers, got {v!r}")
        if not all(1 <= x <= MAX_SIZE for x in v):
            raise ArgumentError(f"{where}: size must be two whole numbers 1..{MAX_SIZE}")
        return (int(v[0]), int(v[1]))
    if kind in ("vec3", "vec6"):
        return _vector(key, v, 3 if kind == "vec3" else 6, where)
    if kind == "planes":
        planes = v if v and isinstance(v[0], list | tuple) else [v]
        out = [_vector(key, p, 6, where) for p in planes]
        if any(not any(p[3:]) for p in out):
            raise ArgumentError(f"{where}: clip plane normal must not be zero")
        return out
    # structures: TOML's {"left_*" = "0.05"} or the command line's ["left_*=0.05", ...]
    items = [f"{k}={s}" for k, s in v.items()] if isinstance(v, dict) else v
    if not isinstance(items, list | tuple) or not all(isinstance(s, str) for s in items):
        raise ArgumentError(f"{where}: structure must be SELECTOR=SPEC texts, got {v!r}")
    return [parse_structure_spec(s) for s in items]


_FIELDS = {"structure": "structures", "clip_plane": "clip_planes"}


def _color(key: str, v: Any, where: str) -> tuple[float, float, float]:
    """A colour as ``#rrggbb`` or three display values 0..1."""
    if isinstance(v, str) and len(v) == 7 and v.startswith("#"):
        try:
            return tuple(int(v[n : n + 2], 16) / 255 for n in (1, 3, 5))  # type: ignore[return-value]
        except ValueError:
            pass
    elif isinstance(v, list | tuple) and len(v) == 3 and all(is_number(c) and 0 <= c <= 1
                                                               for c in v):  # fmt: skip
        return tuple(float(c) for c in v)  # type: ignore[return-value]
    raise ArgumentError(f"{where}: {key} must be #rrggbb or three values 0..1, got {v!r}")


def job_problems(
    values: dict[str, Any], base_dir: Path, where: str
) -> tuple[RenderJob | None, list[LabelVolumesError]]:
    """(the checked job or None, every problem found): each unknown key (with "did you
    mean"), each value of the wrong kind; then, where the values are all usable, the first
    combination :func:`check_job` refuses."""
    problems: list[LabelVolumesError] = [
        ArgumentError(f"{where}: unknown key {k!r}{did_you_mean(k, KEYS)}")
        for k in sorted(set(values) - set(KEYS))
    ]
    given = {}
    for k, v in values.items():
        if v is None or k not in KEYS:
            continue
        try:
            given[k] = _value(k, v, where, base_dir)
        except ArgumentError as exc:
            problems.append(exc)
    if "source" not in given and "source" not in values:
        problems.append(
            ArgumentError(f"{where}: SOURCE (a converted folder or label field) is needed")
        )
    if "output" not in given and "output" not in values:
        problems.append(ArgumentError(f"{where}: -o/--output OUT.png is needed"))
    if problems:
        return None, problems
    job = RenderJob(source=given.pop("source"), output=given.pop("output"))
    for key, value in given.items():
        setattr(job, _FIELDS.get(key, key), value)
    try:
        check_job(job, where)
    except LabelVolumesError as exc:
        return None, [exc]
    return job, []


def job_from_values(values: dict[str, Any], base_dir: Path, where: str) -> RenderJob:
    """A checked job from option values; relative paths are taken from ``base_dir``.

    Unknown keys, values of the wrong kind (``transparent = "no"``, ``turntable = 2.7``) and
    every combination :func:`check_job` refuses raise ArgumentError (exit code 2), every
    problem of the values listed at once (:func:`job_problems`); a missing source or colour
    table raises InputError (exit code 1).
    """
    job, problems = job_problems(values, base_dir, where)
    if problems:
        raise all_at_once(problems)
    assert job is not None
    return job

"""Render jobs as plain data, and their validation: no bpy, no argparse, no TOML.

A :class:`RenderJob` is one image (or one turntable) of an atlas; its :class:`RenderSettings`
are what :func:`.render_settings.configure_render` applies to a scene. The command line, the
TOML scene reader and the add-on build them with :func:`job_from_values` from a plain mapping
of option names (``camera_position``, ``clip_box_invert``, ...) to values and check them with
:func:`check_job`, so that every wrong value is refused with one line (:class:`ArgumentError`,
exit code 2) before anything is loaded or rendered.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError, InputError
from ...convert.manifest import is_atlas_folder
from ..scene.camera import DEFAULT_VIEW_ANGLE_DEG, camera_problem
from ..scene.surfaces import (
    DEFAULT_DISPLAY,
    DEFAULT_SURFACE_ALPHA,
    DISPLAY_MODES,
    parse_display_item,
)
from ..scene.volume_material import (
    COMPOSITING_MODES,
    DEFAULT_ALPHA,
    DEFAULT_UNIT_DISTANCE_MM,
    SHADING_MODES,
)
from .animation import ANIMATION_KEYS, check_animation, frame_count, is_animated, parse_keys
from .output_paths import check_frame_name, check_writable, frame_path, image_format
from .presets import DEFAULT_BACKGROUND, DEFAULT_PRESET, DEFAULT_SIZE, PRESET_NAMES
from .views import STANDARD_VIEWS

__all__ = [
    "COMPOSITINGS",
    "KEYS",
    "SHADINGS",
    "VIEWS",
    "RenderJob",
    "RenderSettings",
    "StructureSpec",
    "check_job",
    "image_paths",
    "job_from_values",
    "parse_structure_spec",
]

SHADINGS = SHADING_MODES
COMPOSITINGS = COMPOSITING_MODES
VIEWS: tuple[str, ...] = tuple(STANDARD_VIEWS)
MAX_SIZE = 16384


@dataclass(frozen=True)
class RenderSettings:
    """What a render of a scene is set up with; see :func:`.render_settings.configure_render`.

    ``background`` is a display colour (sRGB 0..1, like VTK's ``SetBackground``) or None to
    leave the world alone; ``samples`` and ``denoise`` override the preset's; ``threads`` None
    means automatic.
    """

    preset: str = DEFAULT_PRESET
    size: tuple[int, int] = DEFAULT_SIZE
    samples: int | None = None
    background: tuple[float, float, float] | None = DEFAULT_BACKGROUND
    transparent: bool = False
    lit: bool = False
    compositing: str = "linear"
    threads: int | None = None
    denoise: bool | None = None

    def check(self) -> None:
        """Raise ArgumentError (one line) on any value a render cannot use."""
        if self.preset not in PRESET_NAMES:
            raise ArgumentError(
                f"unknown render preset {self.preset!r}; expected one of {', '.join(PRESET_NAMES)}"
            )
        if len(self.size) != 2 or not all(_whole(v) and 1 <= v <= MAX_SIZE for v in self.size):
            raise ArgumentError(
                f"render size must be two whole numbers 1..{MAX_SIZE}, got {self.size!r}"
            )
        if self.samples is not None and not (_whole(self.samples) and self.samples >= 1):
            raise ArgumentError(f"samples must be a whole number >= 1, got {self.samples!r}")
        if self.threads is not None and not (_whole(self.threads) and self.threads >= 1):
            raise ArgumentError(f"threads must be a whole number >= 1, got {self.threads!r}")
        if self.compositing not in COMPOSITINGS:
            raise ArgumentError(
                f"compositing must be one of {', '.join(COMPOSITINGS)}, got {self.compositing!r}"
            )
        if self.background is not None and not (
            len(self.background) == 3
            and all(_number(c) and 0.0 <= c <= 1.0 for c in self.background)
        ):
            raise ArgumentError(f"background takes 3 display values 0..1, got {self.background!r}")


@dataclass
class StructureSpec:
    """What ``--structure SELECTOR=SPEC`` sets on the structures it selects."""

    selector: str
    alpha: float | None = None
    visible: bool | None = None
    color: tuple[float, float, float] | None = None
    clipped: bool | None = None
    #: volume, surface or both (issue 10), and the surface's opacity (``surface:0.4``).
    display: str | None = None
    surface_alpha: float | None = None


@dataclass
class RenderJob:
    """One image (or turntable): the atlas, its look, clip objects, camera and render settings."""

    source: Path
    output: Path
    colors: Path | None = None
    size: tuple[int, int] = DEFAULT_SIZE
    samples: int | None = None
    preset: str = DEFAULT_PRESET
    shading: str = "emission"
    compositing: str = "linear"
    opacity: float = DEFAULT_ALPHA
    unit_distance: float = DEFAULT_UNIT_DISTANCE_MM
    edge: float = 0.0
    structures: list[StructureSpec] = field(default_factory=list)
    clip_planes: list[tuple[float, ...]] = field(default_factory=list)
    clip_box: tuple[float, ...] | None = None
    clip_box_invert: bool = False
    camera_position: tuple[float, float, float] | None = None
    camera_focal_point: tuple[float, float, float] | None = None
    camera_view_up: tuple[float, float, float] | None = None
    camera_view_angle: float = DEFAULT_VIEW_ANGLE_DEG
    view: str | None = None
    turntable: int = 0
    background: tuple[float, float, float] = DEFAULT_BACKGROUND
    transparent: bool = False
    save_blend: Path | None = None
    # Animation and movies (issue 12): keyframe lists of .animation, the movie file.
    frames: int = 0
    camera_path: tuple[Any, ...] = ()
    clip_plane_path: tuple[Any, ...] = ()
    clip_box_path: tuple[Any, ...] = ()
    structure_keys: tuple[Any, ...] = ()
    movie: Path | None = None
    fps: float | None = None
    # Surfaces (issue 10): what every structure shows and the surfaces' opacity.
    look: str = DEFAULT_DISPLAY
    surface_opacity: float = DEFAULT_SURFACE_ALPHA

    @property
    def render_settings(self) -> RenderSettings:
        """The job's render settings (the world is left alone under a transparent film)."""
        return RenderSettings(
            preset=self.preset,
            size=self.size,
            samples=self.samples,
            background=None if self.transparent else self.background,
            transparent=self.transparent,
            lit=self.shading == "lit",
            compositing=self.compositing,
        )


# ---------------------------------------------------------------------------- values -> job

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


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _vector(key: str, v: Any, n: int, where: str) -> tuple[float, ...]:
    if not isinstance(v, list | tuple) or len(v) != n or not all(_number(x) for x in v):
        name = f"--{key.replace('_', '-')}" if where == "command line" else key
        raise ArgumentError(f"{where}: {name} needs {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _value(key: str, v: Any, where: str, base_dir: Path) -> Any:
    """``v`` as the kind of value ``key`` takes; ArgumentError where it is of another kind."""
    kind = KEYS[key]
    if kind == "path":
        if not isinstance(v, str | Path) or not str(v):
            raise ArgumentError(f"{where}: {key} must be a file name, got {v!r}")
        p = Path(v).expanduser()
        return Path(os.path.abspath(p if p.is_absolute() else base_dir / p))
    if kind == "keys":
        return parse_keys(key, v, where)
    if kind == "bool":
        if not isinstance(v, bool):
            raise ArgumentError(f"{where}: {key} must be true or false, got {v!r}")
        return v
    if kind == "int":
        if not _whole(v):
            raise ArgumentError(f"{where}: {key} must be a whole number, got {v!r}")
        return v
    if kind == "float":
        if not _number(v):
            raise ArgumentError(f"{where}: {key} must be a number, got {v!r}")
        return float(v)
    if kind == "choice":
        if v not in _CHOICES[key]:
            raise ArgumentError(
                f"{where}: {key} must be one of {', '.join(_CHOICES[key])}, got {v!r}"
            )
        return v
    if kind == "size":
        if not (isinstance(v, list | tuple) and len(v) == 2 and all(_whole(x) for x in v)):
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


def job_from_values(values: dict[str, Any], base_dir: Path, where: str) -> RenderJob:
    """A checked job from option values; relative paths are taken from ``base_dir``.

    Unknown keys, values of the wrong kind (``transparent = "no"``, ``turntable = 2.7``) and
    every combination :func:`check_job` refuses raise ArgumentError (exit code 2); a missing
    source or colour table raises InputError (exit code 1).
    """
    unknown = sorted(set(values) - set(KEYS))
    if unknown:
        raise ArgumentError(f"{where}: unknown keys {unknown}")
    given = {k: _value(k, v, where, base_dir) for k, v in values.items() if v is not None}
    if "source" not in given:
        raise ArgumentError(f"{where}: SOURCE (a converted folder or label field) is needed")
    if "output" not in given:
        raise ArgumentError(f"{where}: -o/--output OUT.png is needed")
    job = RenderJob(source=given.pop("source"), output=given.pop("output"))
    for key, value in given.items():
        setattr(job, _FIELDS.get(key, key), value)
    check_job(job, where)
    return job


def parse_structure_spec(text: str) -> StructureSpec:
    """Parse ``SELECTOR=SPEC``; SPEC is comma-separated: an opacity, ``hidden``/``visible``,
    a colour ``#rrggbb``, ``not-clipped``/``clipped``, ``volume``/``surface``/``both`` (what
    the structure shows), ``surface:A``/``both:A`` (and the surface's opacity A)."""
    selector, sep, spec = text.rpartition("=")
    if not sep or not selector.strip() or not spec.strip():
        raise ArgumentError(
            f"--structure {text!r}: expected SELECTOR=SPEC, e.g. 'left_*'=0.05 or 17=hidden"
        )
    out = StructureSpec(selector.strip())
    for item in (part.strip().lower() for part in spec.split(",")):
        if item in ("hidden", "hide"):
            out.visible = False
        elif item in ("visible", "show", "shown"):
            out.visible = True
        elif item in ("not-clipped", "unclipped", "noclip"):
            out.clipped = False
        elif item == "clipped":
            out.clipped = True
        elif item.split(":")[0] in DISPLAY_MODES:
            out.display, out.surface_alpha = parse_display_item(item, f"--structure {text!r}")
        elif item.startswith("#") and len(item) == 7:
            try:
                out.color = tuple(int(item[n : n + 2], 16) / 255 for n in (1, 3, 5))
            except ValueError:
                raise ArgumentError(f"--structure {text!r}: bad colour {item!r}") from None
        else:
            try:
                alpha = float(item)
            except ValueError:
                raise ArgumentError(
                    f"--structure {text!r}: {item!r} is not an opacity, hidden, visible, "
                    "#rrggbb, clipped, not-clipped, volume, surface[:A] or both[:A]"
                ) from None
            if not 0.0 <= alpha <= 1.0:
                raise ArgumentError(f"--structure {text!r}: opacity must be in 0..1")
            out.alpha = alpha
    return out


# ---------------------------------------------------------------------------- checks


def check_job(job: RenderJob, where: str) -> None:
    """Refuse (one line) every value or combination the render would reject or ignore.

    Also checks that the outputs can be written (see :func:`.output_paths.check_writable`).
    """
    if not 0.0 <= job.opacity <= 1.0:
        raise ArgumentError(f"{where}: --opacity must be in 0..1, got {job.opacity}")
    if not job.unit_distance > 0:
        raise ArgumentError(f"{where}: --unit-distance must be > 0 mm")
    if not 0.0 <= job.edge <= 1.0:
        raise ArgumentError(f"{where}: --edge must be in 0..1")
    if not 0.0 <= job.surface_opacity <= 1.0:
        raise ArgumentError(f"{where}: --surface-opacity must be in 0..1")
    if job.samples is not None and job.samples < 1:
        raise ArgumentError(f"{where}: --samples must be at least 1")
    if job.turntable < 0:
        raise ArgumentError(f"{where}: --turntable must be >= 0")
    if not 0.0 < job.camera_view_angle < 180.0:
        raise ArgumentError(f"{where}: --camera-view-angle must be in (0, 180) degrees")
    if not all(0.0 <= c <= 1.0 for c in job.background):
        raise ArgumentError(f"{where}: --background takes display values 0..1")
    if job.clip_box is not None:
        b = job.clip_box
        if not (b[0] < b[1] and b[2] < b[3] and b[4] < b[5]):
            raise ArgumentError(f"{where}: --clip-box needs XMIN < XMAX, YMIN < YMAX, ...")
    elif job.clip_box_invert:
        raise ArgumentError(f"{where}: --clip-box-invert needs a --clip-box to invert")
    _check_camera(job, where)
    check_animation(job, where)
    try:
        job.render_settings.check()
        fmt = image_format(job.output)
        if job.transparent and not fmt.alpha:
            raise ArgumentError(
                f"{job.output.name}: {fmt.name} has no alpha channel for --transparent; "
                "use .png, .exr or .tif"
            )
        if is_animated(job):
            check_frame_name(job.output)
        for path in image_paths(job):
            check_writable(path, "image")
        if job.save_blend is not None:
            if job.save_blend.suffix.lower() != ".blend":
                raise ArgumentError(f"--save-blend {job.save_blend}: the file must end in .blend")
            check_writable(job.save_blend, "scene")
        if job.movie is not None:
            check_writable(job.movie, "movie")
    except ArgumentError as exc:
        raise ArgumentError(f"{where}: {exc}") from None
    if not job.source.exists():
        raise InputError(f"source not found: {job.source}")
    if job.colors is not None:
        if is_atlas_folder(job.source):  # a BrainGlobe or OME-Zarr folder takes a table
            raise ArgumentError(
                f"{where}: --colors applies to a label field; {job.source} is a converted "
                "folder, whose colours were fixed when it was converted"
            )
        if not job.colors.is_file():
            raise InputError(f"colour table not found: {job.colors}")


def _check_camera(job: RenderJob, where: str) -> None:
    camera_keys = [k for k in ("camera_position", "camera_focal_point", "camera_view_up")
                   if getattr(job, k) is not None]  # fmt: skip
    if job.view is not None and camera_keys:
        option = "--" + camera_keys[0].replace("_", "-")
        raise ArgumentError(f"{where}: --view {job.view} and {option} exclude each other")
    if job.camera_view_up is not None and job.camera_position is None:
        raise ArgumentError(
            f"{where}: --camera-view-up needs --camera-position (without a position the "
            "framing camera chooses its own view up)"
        )
    if job.camera_position is not None and job.camera_focal_point is not None:
        up = job.camera_view_up or (0.0, 0.0, 1.0)
        problem = camera_problem(job.camera_position, job.camera_focal_point, up)
        if problem is not None:
            raise ArgumentError(f"{where}: {problem}")


def image_paths(job: RenderJob) -> list[Path]:
    """Every image file the job writes, in order (one, or one per turntable frame)."""
    if not is_animated(job):
        return [job.output]
    return [frame_path(job.output, n) for n in range(frame_count(job))]

"""Render jobs as plain data: no bpy, no argparse, no TOML.

A :class:`RenderJob` is one image (or one turntable) of an atlas; its :class:`RenderSettings`
are what :func:`..render.settings.configure_render` applies to a scene. The command line, the
TOML scene reader and the add-on build them with :func:`.values.job_from_values` from a plain
mapping of option names (``camera_position``, ``clip_box_invert``, ...) to values, which checks
them with :func:`.checks.check_job`, so that every wrong value is refused with one line
(:class:`ArgumentError`, exit code 2) before anything is loaded or rendered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError
from .animation import frame_count, is_animated
from .looks import (
    COMPOSITING_MODES,
    DEFAULT_ALPHA,
    DEFAULT_DISPLAY,
    DEFAULT_SURFACE_ALPHA,
    DISPLAY_MODES,
    SHADING_MODES,
    parse_display_item,
)
from .numbers import is_number, is_whole
from .output_paths import frame_path
from .presets import DEFAULT_BACKGROUND, DEFAULT_PRESET, DEFAULT_SIZE, PRESET_NAMES
from .views import STANDARD_VIEWS, TURNTABLE_AXES
from .vtk_camera import DEFAULT_VIEW_ANGLE_DEG

__all__ = [
    "COMPOSITINGS",
    "DEFAULT_DEVICE",
    "DEVICES",
    "DEVICE_HELP",
    "LEGEND_PLACES",
    "MAX_SIZE",
    "OVERLAY_CORNERS",
    "SHADINGS",
    "TURNTABLE_AXIS_NAMES",
    "VIEWS",
    "RenderJob",
    "RenderSettings",
    "StructureSpec",
    "image_paths",
    "parse_structure_spec",
    "split_selectors",
]

SHADINGS = SHADING_MODES
COMPOSITINGS = COMPOSITING_MODES
VIEWS: tuple[str, ...] = tuple(STANDARD_VIEWS)
#: What a turntable may turn about (``--turntable-axis``).
TURNTABLE_AXIS_NAMES: tuple[str, ...] = tuple(TURNTABLE_AXES)
MAX_SIZE = 16384
#: Where a render runs (``--device``; see :mod:`..render.device`) and the default: the CPU,
#: where the presets were measured.
DEVICE_HELP: dict[str, str] = {
    "cpu": "the CPU (the presets were measured there)",
    "gpu": "Cycles' best GPU backend (OptiX, CUDA, HIP, oneAPI, Metal); refused if there is none",
    "auto": "a GPU where there is one, else the CPU (the progress says which)",
}
DEVICES: tuple[str, ...] = tuple(DEVICE_HELP)
DEFAULT_DEVICE = "cpu"
#: Where a figure overlay sits (``--scale-bar-corner``, ``--legend-corner``, ``--axes-corner``).
OVERLAY_CORNERS: tuple[str, ...] = ("bottom-right", "bottom-left", "top-right", "top-left")
#: Where the legend goes: a corner, or ``beside`` the picture (the image widened for it).
LEGEND_PLACES: tuple[str, ...] = (*OVERLAY_CORNERS, "beside")


@dataclass(frozen=True)
class RenderSettings:
    """What a render of a scene is set up with; see :func:`..render.settings.configure_render`.

    ``background`` is a display colour (sRGB 0..1, like VTK's ``SetBackground``) or None to
    leave the world alone; ``samples`` and ``denoise`` override the preset's; ``threads`` None
    means automatic.
    """

    preset: str = DEFAULT_PRESET
    size: tuple[int, int] = DEFAULT_SIZE
    samples: int | None = None
    background: tuple[float, float, float] | None = DEFAULT_BACKGROUND
    transparent: bool = False
    #: emission, lit (emission-absorption from a light grid) or lit-traced (scattering).
    shading: str = "emission"
    compositing: str = "linear"
    threads: int | None = None
    denoise: bool | None = None
    device: str = DEFAULT_DEVICE

    @property
    def lit(self) -> bool:
        """Whether lights matter (a light is added where the scene has none)."""
        return self.shading != "emission"

    @property
    def traced(self) -> bool:
        """Whether the render path-traces scattering (lit-traced: the lit samples, bounces and
        denoising of the preset)."""
        return self.shading == "lit-traced"

    def check(self) -> None:
        """Raise ArgumentError (one line) on any value a render cannot use."""
        if self.preset not in PRESET_NAMES:
            raise ArgumentError(
                f"unknown render preset {self.preset!r}; expected one of {', '.join(PRESET_NAMES)}"
            )
        if len(self.size) != 2 or not all(is_whole(v) and 1 <= v <= MAX_SIZE for v in self.size):
            raise ArgumentError(
                f"render size must be two whole numbers 1..{MAX_SIZE}, got {self.size!r}"
            )
        if self.samples is not None and not (is_whole(self.samples) and self.samples >= 1):
            raise ArgumentError(f"samples must be a whole number >= 1, got {self.samples!r}")
        if self.threads is not None and not (is_whole(self.threads) and self.threads >= 1):
            raise ArgumentError(f"threads must be a whole number >= 1, got {self.threads!r}")
        if self.shading not in SHADINGS:
            raise ArgumentError(
                f"shading must be one of {', '.join(SHADINGS)}, got {self.shading!r}"
            )
        if self.device not in DEVICES:
            raise ArgumentError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        if self.compositing not in COMPOSITINGS:
            raise ArgumentError(
                f"compositing must be one of {', '.join(COMPOSITINGS)}, got {self.compositing!r}"
            )
        if self.background is not None and not (
            len(self.background) == 3
            and all(is_number(c) and 0.0 <= c <= 1.0 for c in self.background)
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
    device: str = DEFAULT_DEVICE
    preset: str = DEFAULT_PRESET
    shading: str = "emission"
    compositing: str = "linear"
    opacity: float = DEFAULT_ALPHA
    #: mm; None: the atlas's own, one voxel's edge (its manifest's ``unit_distance_mm``).
    unit_distance: float | None = None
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
    #: What the turntable turns about: a key of :data:`.views.TURNTABLE_AXES`.
    turntable_axis: str = "view-up"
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
    # Figures (issue 20): overlays drawn on the image (see ..image.overlays), the camera's
    # projection. ``scale_bar``: mm, "auto" or None; ``legend``: selectors or None.
    scale_bar: float | str | None = None
    scale_bar_corner: str = "bottom-right"
    legend: str | None = None
    legend_corner: str = "top-right"
    axes: bool = False
    axes_corner: str = "bottom-left"
    #: Selectors of the structures labelled by name (with leader lines), or None.
    annotate: str | None = None
    svg: bool = False
    #: The overlays' colour (display sRGB 0..1); None: black or white by the background.
    overlay_color: tuple[float, float, float] | None = None
    orthographic: bool = False
    #: "left" or "right": only that hemisphere, by the atlas's hemisphere map (BrainGlobe).
    hemisphere: str | None = None
    # Time series (issue 21, see .series): the time point shown (None: every one, a frame
    # each or frames_per_time_point), keys of time points to frames; series_length is the
    # atlas's number of time points (0: no series), found when the job is read.
    time: int | None = None
    frames_per_time_point: int | None = None
    time_path: tuple[Any, ...] = ()
    series_length: int = 0
    #: mm from the image's centre to its top edge (VTK's parallel scale); None: what the
    #: perspective camera shows at its focal point.
    parallel_scale: float | None = None
    # Your data in the atlas (issue 20; see .userdata): point files drawn as spheres (radius
    # in mm, None: the atlas's default), SWC neurons as tubes (times neuron_scale, coloured
    # per "neuron" or per compartment "type").
    points: list[Path] = field(default_factory=list)
    point_radius: float | None = None
    neurons: list[Path] = field(default_factory=list)
    neuron_scale: float = 1.0
    neuron_color: str = "neuron"

    @property
    def render_settings(self) -> RenderSettings:
        """The job's render settings (the world is left alone under a transparent film)."""
        return RenderSettings(
            preset=self.preset,
            size=self.size,
            samples=self.samples,
            background=None if self.transparent else self.background,
            transparent=self.transparent,
            shading=self.shading,
            compositing=self.compositing,
            device=self.device,
        )


def split_selectors(text: str | None) -> list[str]:
    """The selectors of a comma-separated list (``--legend``, ``--annotate``), stripped, empty
    ones left out."""
    return [part.strip() for part in (text or "").split(",") if part.strip()]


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


def image_paths(job: RenderJob) -> list[Path]:
    """Every image file the job writes, in order (one, or one per turntable frame)."""
    if not is_animated(job):
        return [job.output]
    return [frame_path(job.output, n) for n in range(frame_count(job))]

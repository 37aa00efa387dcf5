"""Checks of a whole render job: every value or combination a render would reject or ignore,
refused with one line before anything is loaded or rendered (its animation's keys and every
interpolated frame included).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ...convert.errors import ArgumentError, InputError, LabelVolumesError
from ...convert.grids.hemispheres import NO_MAP
from ...convert.manifest import Manifest, is_atlas_folder, read_manifest
from ...convert.tables.hierarchy import did_you_mean, structures_selected
from .animation import ANIMATION_KEYS, frame_count, is_animated, structure_values
from .frames import frame_of
from .jobs import RenderJob, image_paths, split_selectors
from .output_paths import check_frame_name, check_writable, image_format
from .series import check_series
from .userdata.job import check_user_data, data_plan
from .vtk_camera import camera_problem

__all__ = [
    "check_animation",
    "check_figure",
    "check_frames",
    "check_job",
    "resolve_series",
    "selector_problems",
]


def check_job(job: RenderJob, where: str) -> None:
    """Refuse (one line) every value or combination the render would reject or ignore.

    Also checks that the outputs can be written (see :func:`.output_paths.check_writable`).
    """
    if not 0.0 <= job.opacity <= 1.0:
        raise ArgumentError(f"{where}: --opacity must be in 0..1, got {job.opacity}")
    if job.unit_distance is not None and not job.unit_distance > 0:
        raise ArgumentError(f"{where}: --unit-distance must be > 0 mm")
    if not 0.0 <= job.edge <= 1.0:
        raise ArgumentError(f"{where}: --edge must be in 0..1")
    if not 0.0 <= job.surface_opacity <= 1.0:
        raise ArgumentError(f"{where}: --surface-opacity must be in 0..1")
    if job.samples is not None and job.samples < 1:
        raise ArgumentError(f"{where}: --samples must be at least 1")
    if job.turntable < 0:
        raise ArgumentError(f"{where}: --turntable must be >= 0")
    if job.turntable_axis != "view-up" and not job.turntable:
        raise ArgumentError(f"{where}: --turntable-axis needs --turntable N (frames of the turn)")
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
    check_figure(job, where)
    check_user_data(job, where)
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
    data_plan(job)  # the point and neuron files read and checked (InputError)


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


def check_figure(job: RenderJob, where: str) -> None:
    """Overlays need a PNG (they are drawn into its pixels) and a corner each; a parallel
    scale needs an orthographic camera."""
    drawn = [name for name, on in (("--scale-bar", job.scale_bar is not None),
             ("--legend", job.legend is not None), ("--axes", job.axes),
             ("--annotate", job.annotate is not None)) if on]  # fmt: skip
    if job.svg and not drawn:
        raise ArgumentError(f"{where}: --svg writes the overlays: add --scale-bar, --legend, "
                            "--axes or --annotate")  # fmt: skip
    if drawn and job.output.suffix.lower() != ".png":
        raise ArgumentError(f"{where}: {drawn[0]} is drawn into PNG images; {job.output.name} "
                            "is not one (write .png, then convert it if need be)")  # fmt: skip
    corners: dict[str, list[str]] = {}
    for name, corner, on in (
        ("the scale bar", job.scale_bar_corner, job.scale_bar is not None),
        ("the legend", job.legend_corner, job.legend is not None),
        ("the axes", job.axes_corner, job.axes),
    ):
        if on:
            corners.setdefault(corner, []).append(name)
    for corner, names in corners.items():
        if len(names) > 1:
            raise ArgumentError(f"{where}: {' and '.join(names)} are both in the {corner} "
                                "corner: give one another corner")  # fmt: skip
    if job.parallel_scale is not None:
        if not job.orthographic:
            raise ArgumentError(f"{where}: --parallel-scale needs --orthographic")
        if not job.parallel_scale > 0:
            raise ArgumentError(f"{where}: --parallel-scale must be > 0 mm")


def check_animation(job: RenderJob, where: str) -> None:
    """Refuse (one line) animation values that contradict each other or the job."""
    if job.frames < 0:
        raise ArgumentError(f"{where}: frames must be >= 0")
    if job.turntable and job.frames and job.turntable != job.frames:
        raise ArgumentError(
            f"{where}: turntable = {job.turntable} is one revolution in {job.turntable} frames; "
            f"frames = {job.frames} disagrees (give one of them)"
        )
    if job.camera_path and (job.turntable or job.view or job.camera_position is not None):
        raise ArgumentError(
            f"{where}: camera_path moves the camera itself; it excludes turntable, view and "
            "camera_position"
        )
    if job.clip_box_path and job.clip_box is not None:
        raise ArgumentError(f"{where}: clip_box_path and clip_box exclude each other")
    n = frame_count(job)
    for name in ANIMATION_KEYS:
        late = [k.frame for k in getattr(job, name) if k.frame >= n]
        if late:
            raise ArgumentError(
                f"{where}: {name} has a key on frame {late[0]}, past the last frame {n - 1}"
            )
    if job.fps is not None and not (0 < job.fps <= 1000):
        raise ArgumentError(f"{where}: fps must be in (0, 1000], got {job.fps}")
    if job.movie is not None:
        if job.movie.suffix.lower() != ".mp4":
            raise ArgumentError(f"{where}: movie {job.movie}: the file must end in .mp4")
        if any(v % 2 for v in job.size):
            raise ArgumentError(
                f"{where}: movie {job.movie.name}: H.264 needs an even width and height, "
                f"got {job.size[0]}x{job.size[1]}"
            )
    check_frames(job, where)


def check_frames(job: RenderJob, where: str) -> None:
    """Refuse a job whose interpolated cameras or clip planes degenerate on some frame."""
    if not (job.camera_path or job.clip_plane_path):
        return
    for n in range(frame_count(job)):
        still = frame_of(job, n).job
        if job.camera_path:
            problem = camera_problem(
                still.camera_position, still.camera_focal_point, still.camera_view_up
            )
            if problem is not None:
                raise ArgumentError(f"{where}: camera_path on frame {n}: {problem}")
        if job.clip_plane_path and np.linalg.norm(still.clip_planes[-1][3:]) < 1e-9:
            raise ArgumentError(f"{where}: clip_plane_path on frame {n}: the normal is zero")


def selector_problems(jobs: Sequence[RenderJob]) -> list[str]:
    """Every ``--structure`` selector (and animation key's) of ``jobs`` that matches no
    structure of its job's atlas, one line each (naming the job where there are several),
    with "did you mean": checked
    before the first render where the atlas is known (a converted folder, or a label field
    already in the cache); a field still to convert is checked when it is loaded."""
    problems = []
    for n, job in enumerate(jobs, start=1):
        selectors = [s.selector for s in job.structures]
        if job.structure_keys:
            selectors += [sel for sel, _, _ in structure_values(job.structure_keys, 0)]
        named = [("--structure", s) for s in selectors]
        named += [("--legend", s) for s in split_selectors(job.legend) if s != "*"]
        named += [("--annotate", s) for s in split_selectors(job.annotate)]
        wanted = named or job.hemisphere
        manifest = _known_manifest(job) if wanted else None  # keying a field reads it
        if manifest is None:
            continue
        which = f"job {n} ({job.source.name} -> {job.output.name}): " if len(jobs) > 1 else ""
        if job.hemisphere and manifest.hemispheres is None:
            problems.append(f"{which}--hemisphere: {job.source.name} {NO_MAP}")
        for option, selector in dict.fromkeys(named):
            if not structures_selected(manifest, selector):
                hint = did_you_mean(manifest, selector)
                problems.append(f"{which}{option} {selector!r} matches no structure{hint}")
    return problems


def resolve_series(job: RenderJob, where: str) -> None:
    """Give the job its atlas's number of time points (:attr:`RenderJob.series_length`, 0
    where the atlas is no series or not known yet: a label field still to convert) and check
    its time options against them (:func:`.series.check_series`); a series rendered whole
    writes numbered frames, checked as an animation's."""
    manifest = _known_manifest(job)
    job.series_length = len(getattr(manifest, "time_points", None) or []) if manifest else 0
    if manifest is None and job.source.exists() and not is_atlas_folder(job.source):
        from ...convert.series import open_series

        try:  # a label field still to convert: its header tells (a bad one fails its job)
            series = open_series(job.source)
        except LabelVolumesError:
            series = None
        job.series_length = series.count if series is not None else 0
    check_series(job, where)
    if job.series_length and is_animated(job):
        check_animation(job, where)


def _known_manifest(job: RenderJob) -> Manifest | None:
    """The manifest of the job's atlas where it is on disk already (else None)."""
    from ...convert.cache import cache_folder

    folder = job.source if is_atlas_folder(job.source) else None
    if folder is None and job.source.is_file():
        cached = cache_folder(job.source, job.colors)
        folder = cached if is_atlas_folder(cached) else None
    if folder is None:
        return None
    try:
        return read_manifest(folder)
    except (OSError, ValueError, LabelVolumesError):
        return None

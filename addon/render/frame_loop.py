"""Render a list of :class:`..plan.frames.Frame` in this process's Blender session.

The one render loop of the command line, its ``--workers`` processes and its Dask tasks: each
frame's still job is built into the scene (atlas loaded once per source, then its looks, clips
and render settings set anew, so a frame never depends on the frame rendered before it), the
camera placed (a turntable's orbit applied to the job's camera), the image rendered and its
sidecar written; an image of nothing but background is told in one line on stderr. Uses
bpy.data, except :func:`.still.render_still` and saving a ``--save-blend`` scene.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ...convert.errors import LabelVolumesError
from ...convert.progress import Say, say_nothing, terminal_progress
from ..image.overlays import Overlays, annotated, frame_overlays, wants_overlays
from ..plan.frames import Frame, batch_frames, is_done, write_sidecar
from ..plan.jobs import RenderJob
from ..plan.views import turntable_axis
from ..plan.vtk_camera import orbit_camera
from ..properties.panel_state import panel_properties, store_panel_state
from ..scene.atlas import Atlas
from ..scene.build import job_camera, job_unit_distance, place_camera
from ..scene.camera import camera_as_vtk, set_vtk_camera
from ..scene.combined.parking import members_parked
from ..scene.combined.volume import discard_combined
from ..scene.framing import visible_centres_mm
from .blank import blank_line, shows_only_background
from .job_scene import build_scene, job_volumes

__all__ = ["OnFailure", "OnFrame", "render_frames", "render_jobs", "save_blend"]

#: Told of each frame: (frame, "start"), then (frame, "done"); or (frame, "skipped") where it
#: was rendered before with the same settings.
OnFrame = Callable[[Frame, str], None]
#: Told of a frame whose job failed, and why.
OnFailure = Callable[[Frame, LabelVolumesError], None]


def _nothing(frame: Frame, what: str) -> None:
    """An OnFrame that does nothing."""


def render_frames(
    frames: Sequence[Frame],
    say: Say = say_nothing,
    on_frame: OnFrame = _nothing,
    skip_done: bool = True,
    on_failure: OnFailure | None = None,
) -> list[Path]:
    """Render ``frames`` (skipping those already rendered with the same settings); returns
    the images written. Blender is reset first, unless every frame is already done.

    ``say`` gets the lines of the scene build (a label field converted into the cache). A
    frame that fails (a bad source, a failed write: :class:`LabelVolumesError`) raises, or,
    with ``on_failure``, is told to it and the batch goes on with the next job's frames (the
    failed job's other frames are not tried; Blender is reset).
    """
    todo = []
    for f in frames:
        if skip_done and is_done(f):
            on_frame(f, "skipped")
        else:
            todo.append(f)
    if not todo:
        return []
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    loaded: dict = {}
    written: list[Path] = []
    failed: set[int] = set()  # jobs that failed: their other frames are not tried
    with panel_properties():
        for frame in todo:
            if frame.job_index in failed:
                continue
            try:
                written.append(_render_frame(frame, bpy.data.scenes[0], loaded, say, on_frame))
            except LabelVolumesError as exc:
                if on_failure is None:
                    raise
                on_failure(frame, exc)
                failed.add(frame.job_index)
                bpy.ops.wm.read_factory_settings(use_empty=True)  # nothing of it stays
                loaded.clear()
    return written


def _render_frame(frame: Frame, scene: Any, loaded: dict, say: Say, on_frame: OnFrame) -> Path:
    """Build the frame's scene, place the camera, render the image and (the last frame of a
    job with ``save_blend``) save the scene; returns the image."""
    job = frame.job
    atlas = build_scene(job, scene, loaded, say, volumes=False)
    cam = job_camera(atlas, job)
    if frame.orbit_deg is not None:
        if cam is None:
            place_camera(scene, atlas, None, steady=True)
            cam = camera_as_vtk(scene, atlas)
        axis = turntable_axis(job.turntable_axis, atlas.manifest.space)
        cam = orbit_camera(cam, frame.orbit_deg, axis)
    place_camera(scene, atlas, cam, steady=frame.animated)
    if cam is None and (job.orthographic or wants_overlays(job)):
        cam = camera_as_vtk(scene, atlas)  # the framing camera; its focal point: the centre
    if job.orthographic:  # the camera placed, made parallel: the same framing
        cam = cam.orthographic(job.parallel_scale)
        set_vtk_camera(scene, cam, atlas.atlas_to_world, bounds_mm=atlas.bounds_mm())
    job_volumes(scene, job, say)  # the camera placed: the combined volume's detail follows it
    overlays = None
    if wants_overlays(job):
        centres = None
        if job.annotate is not None:
            centres = visible_centres_mm(atlas, annotated(atlas.manifest, job.annotate))
        overlays = frame_overlays(job, atlas.manifest, cam, centres=centres)
    frame.path.parent.mkdir(parents=True, exist_ok=True)
    on_frame(frame, "start")
    path = _render(scene, frame, overlays)
    _tell_if_blank(frame, atlas)
    if frame.save_blend is not None:
        discard_combined(atlas.root)  # the file renders without the render cache
        store_panel_state(scene, atlas, job)
        frame.save_blend.parent.mkdir(parents=True, exist_ok=True)
        say(f"saving {frame.save_blend}")
        save_blend(frame.save_blend)  # without Blender's 'Info: Saved as ...'
    on_frame(frame, "done")
    return path


def _render(scene: Any, frame: Frame, overlays: Overlays | None) -> Path:
    """Render the frame's image (its overlays drawn in before it is put in place, and their
    SVG written after), then its sidecar: the frame is done once all are there."""
    from .still import render_still

    finish = None if overlays is None else overlays.burn
    with members_parked(scene):
        path = render_still(scene, frame.path, progress=terminal_progress("rendering"),
                            finish=finish)  # fmt: skip
    if overlays is not None:
        overlays.write_svg(path, frame.job.size)
    write_sidecar(frame)
    return path


def _tell_if_blank(frame: Frame, atlas: Atlas) -> None:
    """One line on stderr where the image shows nothing but the background."""
    job = frame.job
    if shows_only_background(frame.path, job.background, job.transparent):
        unit = job_unit_distance(atlas, job)
        line = blank_line(frame.path, job.opacity, unit, atlas.manifest.unit_distance_mm)
        print(line, file=sys.stderr, flush=True)


def render_jobs(jobs: list[RenderJob], say: Say = say_nothing) -> list[Path]:
    """Render every image of every job in this Blender session; returns the images written.

    Each job's scene holds its own atlas only; ``--save-blend`` files open with the panel's
    state (see :func:`..properties.panel_state.store_panel_state`). The one render loop is
    :func:`render_frames` (animation frames rendered before with the same
    settings are skipped).
    """
    return render_frames(batch_frames(jobs), say=say)


def save_blend(path: Path) -> None:
    """Save the open file as ``path`` without Blender's ``Info: Saved as ...`` line.

    Blender prints an operator's reports through Python's ``sys.stdout``, which
    :func:`.blender_output.hidden_output` leaves writing; callers say what they save themselves.
    """
    import bpy

    with contextlib.redirect_stdout(io.StringIO()):
        bpy.ops.wm.save_as_mainfile(filepath=str(Path(path).resolve()), check_existing=False)

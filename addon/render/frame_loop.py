"""Render a list of :class:`.frames.Frame` in this process's Blender session.

The one render loop of the command line, its ``--workers`` processes and its Dask tasks: each
frame's still job is built into the scene (atlas loaded once per source, then its looks, clips
and render settings set anew, so a frame never depends on the frame rendered before it), the
camera placed (a turntable's orbit applied to the job's camera), the image rendered and its
sidecar written. Uses bpy.data, except :func:`.render_settings.render_still` and saving a
``--save-blend`` scene.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..plan.frames import Frame, is_done, write_sidecar
from ..scene.camera import VtkCamera

__all__ = ["orbit_camera", "render_frames"]

#: Told of each frame: (frame, "start"), then (frame, "done"); or (frame, "skipped") where it
#: was rendered before with the same settings.
OnFrame = Callable[[Frame, str], None]


def _nothing(frame: Frame, what: str) -> None:
    """An OnFrame that does nothing."""


def orbit_camera(cam: VtkCamera, degrees: float) -> VtkCamera:
    """``cam`` turned by ``degrees`` about its view-up axis through the focal point."""
    p = np.asarray(cam.position, float)
    f = np.asarray(cam.focal_point, float)
    up = np.asarray(cam.view_up, float)
    up = up / np.linalg.norm(up)
    a = np.radians(degrees)
    v = p - f
    r = v * np.cos(a) + np.cross(up, v) * np.sin(a) + up * np.dot(up, v) * (1 - np.cos(a))
    return VtkCamera(tuple((f + r).tolist()), cam.focal_point, cam.view_up, cam.view_angle_deg)


def render_frames(
    frames: Sequence[Frame],
    report: Callable[[str], None] | None = None,
    on_frame: OnFrame = _nothing,
    skip_done: bool = True,
) -> list[Path]:
    """Render ``frames`` (skipping those already rendered with the same settings); returns
    the images written. Blender is reset first, unless every frame is already done.

    ``report`` gets the lines of the scene build (a label field converted into the cache).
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

    from ..scene.build import (
        build_scene,
        camera_as_vtk,
        job_camera,
        panel_properties,
        place_camera,
        save_blend,
        store_panel_state,
    )

    say = report or (lambda line: None)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.data.scenes[0]
    loaded: dict = {}
    written: list[Path] = []
    with panel_properties():
        for frame in todo:
            job = frame.job
            atlas = build_scene(job, scene, loaded, say)
            cam = job_camera(atlas, job)
            if frame.orbit_deg is not None:
                if cam is None:
                    place_camera(scene, atlas, None)
                    cam = camera_as_vtk(scene, atlas)
                cam = orbit_camera(cam, frame.orbit_deg)
            place_camera(scene, atlas, cam)
            frame.path.parent.mkdir(parents=True, exist_ok=True)
            on_frame(frame, "start")
            written.append(_render(scene, frame))
            if frame.save_blend is not None:
                store_panel_state(scene, atlas, job)
                frame.save_blend.parent.mkdir(parents=True, exist_ok=True)
                say(f"saving {frame.save_blend}")
                save_blend(frame.save_blend)  # without Blender's 'Info: Saved as ...'
            on_frame(frame, "done")
    return written


def _render(scene: Any, frame: Frame) -> Path:
    from .settings import render_still

    path = render_still(scene, frame.path)
    write_sidecar(frame)
    return path

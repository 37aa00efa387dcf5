"""Turn render jobs into a Blender scene and images: atlas, looks, clips, camera, settings."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import atlas as atlas_mod
from . import clip, materials
from .camera import VtkCamera, frame_bounds_camera, set_vtk_camera, standard_view
from .render_cli import RenderArgumentError
from .render_settings import configure_render, render_still


class SelectorError(RenderArgumentError):
    """A --structure selector matches no structure (a bad argument: exit code 2)."""


def apply_looks(atlas: atlas_mod.Atlas, job: Any) -> None:
    """Atlas-wide opacity and shading, then each --structure spec in order."""
    materials.set_shading(atlas.material, job.shading)
    materials.set_compositing(atlas.material, job.compositing)
    materials.set_edge_emphasis(atlas.material, job.edge)
    table = {s.label: s for s in atlas.manifest.structures}
    for label, obj in atlas.structures.items():
        materials.set_structure_look(
            obj,
            color_srgb=table[label].color,
            alpha=job.opacity,
            unit_distance_mm=job.unit_distance,
            visible=True,
            clipped=True,
        )
    for spec in job.structures:
        selected = atlas_mod.structures_matching(atlas, spec.selector)
        if not selected:
            raise SelectorError(f"--structure {spec.selector!r} matches no structure")
        for obj in selected:
            materials.set_structure_look(
                obj, color_srgb=spec.color, alpha=spec.alpha, visible=spec.visible,
                clipped=spec.clipped,
            )  # fmt: skip


def apply_clips(atlas: atlas_mod.Atlas, job: Any) -> None:
    """Replace the atlas's clip objects by the job's planes and box."""
    for obj in clip.clip_objects(atlas.root):
        clip.remove_clip(obj)
    lo, hi = atlas.bounds_mm()
    size = 1.2 * float(np.linalg.norm(np.subtract(hi, lo)))
    for plane in job.clip_planes:
        clip.add_clip_plane(atlas.root, plane[:3], plane[3:], size_mm=size)
    if job.clip_box is not None:
        b = job.clip_box
        clip.add_clip_box(atlas.root, (b[0], b[2], b[4]), (b[1], b[3], b[5]), job.clip_box_invert)
    clip.rebuild_clip_group(atlas.root)


def job_camera(atlas: atlas_mod.Atlas, job: Any) -> VtkCamera | None:
    """The VTK camera the job asks for, or None for the default framing camera."""
    lo, hi = atlas.bounds_mm()
    centre = tuple((np.add(lo, hi) / 2).tolist())
    if job.view:
        aspect = job.size[0] / job.size[1]
        return standard_view(
            job.view, lo, hi, atlas.manifest.space, view_angle_deg=job.camera_view_angle,
            aspect=aspect,
        )  # fmt: skip
    if job.camera_position is None and job.camera_focal_point is None:
        return None
    focal = job.camera_focal_point or centre
    if job.camera_position is None:
        radius = float(np.linalg.norm(np.subtract(hi, lo))) / 2
        distance = 1.1 * radius / np.sin(np.radians(job.camera_view_angle) / 2)
        position = tuple(np.add(focal, (0.0, -distance, 0.0)).tolist())
    else:
        position = job.camera_position
    up = job.camera_view_up or (0.0, 0.0, 1.0)
    return VtkCamera(position, focal, up, job.camera_view_angle)


def place_camera(scene: Any, atlas: atlas_mod.Atlas, cam: VtkCamera | None) -> Any:
    """Set the VTK camera, or a camera framing the whole atlas."""
    lo, hi = atlas.bounds_mm()
    if cam is None:
        return frame_bounds_camera(scene, lo, hi, atlas.atlas_to_world)
    return set_vtk_camera(scene, cam, atlas.atlas_to_world, bounds_mm=(lo, hi))


def turntable_cameras(cam: VtkCamera, frames: int) -> list[VtkCamera]:
    """``frames`` cameras on a circle around the focal point, about the view-up axis."""
    p = np.asarray(cam.position, float)
    f = np.asarray(cam.focal_point, float)
    up = np.asarray(cam.view_up, float)
    up = up / np.linalg.norm(up)
    out = []
    for n in range(frames):
        a = 2 * np.pi * n / frames
        v = p - f
        # Rodrigues' rotation of v about up by angle a
        r = v * np.cos(a) + np.cross(up, v) * np.sin(a) + up * np.dot(up, v) * (1 - np.cos(a))
        out.append(
            VtkCamera(tuple((f + r).tolist()), cam.focal_point, cam.view_up, cam.view_angle_deg)
        )
    return out


def frame_path(output: Path, n: int) -> Path:
    """The file of turntable frame n: ``{frame}`` in the name, or ``_NNN`` before .png."""
    if "{frame" in output.name:
        return output.with_name(output.name.format(frame=n))
    return output.with_name(f"{output.stem}_{n:03d}{output.suffix}")


def build_scene(job: Any, scene: Any | None = None, loaded: dict | None = None) -> atlas_mod.Atlas:
    """Load (or reuse) the job's atlas and set looks, clips and render settings."""
    import bpy

    scene = scene or bpy.data.scenes[0]
    key = (str(job.source.resolve()), str(job.colors))
    atlas = (loaded or {}).get(key)
    if atlas is None:
        atlas = atlas_mod.load(job.source, job.colors, scene=scene)
        if loaded is not None:
            loaded[key] = atlas
    apply_looks(atlas, job)
    apply_clips(atlas, job)
    configure_render(
        scene, preset=job.preset, size=job.size, samples=job.samples,
        background=None if job.transparent else job.background, transparent=job.transparent,
        lit=job.shading == "lit",
        compositing=job.compositing,
    )  # fmt: skip
    if job.shading == "lit":
        ensure_default_light(scene)
    return atlas


def ensure_default_light(scene: Any) -> Any:
    """A sun light for lit shading where the scene has no light."""
    import bpy

    if any(o.type == "LIGHT" for o in scene.objects):
        return None
    light = bpy.data.lights.new("Label Volumes Sun", "SUN")
    light.energy = 3.0
    obj = bpy.data.objects.new("Label Volumes Sun", light)
    obj.rotation_euler = (0.7, 0.2, 0.6)
    scene.collection.objects.link(obj)
    return obj


def render_jobs(jobs: list[Any], report: Callable[[str], None] = lambda line: None) -> list[Path]:
    """Render every job in one Blender session; returns the images written."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.data.scenes[0]
    loaded: dict = {}
    written: list[Path] = []
    images = sum(max(1, j.turntable) for j in jobs)
    for job in jobs:
        atlas = build_scene(job, scene, loaded)
        cam = job_camera(atlas, job)
        if job.turntable:
            if cam is None:
                place_camera(scene, atlas, None)
                cam = camera_as_vtk(scene, atlas)
            views = [
                (frame_path(job.output, n), c)
                for n, c in enumerate(turntable_cameras(cam, job.turntable))
            ]
        else:
            views = [(job.output, cam)]
        for path, view in views:
            place_camera(scene, atlas, view)
            path.parent.mkdir(parents=True, exist_ok=True)
            w, h = job.size
            report(f"[{len(written) + 1}/{images}] rendering {path} ({w}x{h}, {job.preset})")
            written.append(render_still(scene, path))
        if job.save_blend is not None:
            job.save_blend.parent.mkdir(parents=True, exist_ok=True)
            bpy.ops.wm.save_as_mainfile(
                filepath=str(job.save_blend.resolve()), check_existing=False
            )
    return written


def camera_as_vtk(scene: Any, atlas: atlas_mod.Atlas) -> VtkCamera:
    """The scene camera expressed as VTK parameters in atlas mm."""
    cam = scene.camera
    to_atlas = atlas.atlas_to_world.inverted()
    m = to_atlas @ cam.matrix_world
    position = m.translation
    from mathutils import Vector

    forward = (m.to_3x3() @ Vector((0, 0, -1))).normalized()
    up = (m.to_3x3() @ Vector((0, 1, 0))).normalized()
    lo, hi = atlas.bounds_mm()
    centre = np.add(lo, hi) / 2
    distance = float(np.dot(np.subtract(centre, position), forward))
    focal = np.asarray(position) + distance * np.asarray(forward)
    angle = float(np.degrees(cam.data.angle_y))
    return VtkCamera(tuple(position), tuple(focal.tolist()), tuple(up), angle)

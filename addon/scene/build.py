"""A render job's look in an atlas's scene: structure looks, clip objects, camera, a light.

:func:`..render.job_scene.build_scene` puts these together with the render settings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...convert.errors import ArgumentError
from ...convert.tables.hierarchy import did_you_mean
from ..plan.jobs import RenderJob
from ..plan.views import standard_view
from ..plan.vtk_camera import SEED_CAMERA, VtkCamera
from . import clip
from . import volume_material as materials
from .atlas import Atlas, structures_matching
from .camera import frame_bounds_camera, set_vtk_camera
from .framing import visible_camera
from .look import set_structure_look
from .objects import HEMISPHERE_PROP

__all__ = [
    "apply_clips",
    "apply_looks",
    "ensure_default_light",
    "job_camera",
    "job_unit_distance",
    "place_camera",
]


def job_unit_distance(atlas: Atlas, job: RenderJob) -> float:
    """The unit distance (mm) of the job's opacity: its own, else the atlas's (one voxel)."""
    return job.unit_distance if job.unit_distance is not None else atlas.manifest.unit_distance_mm


def apply_looks(atlas: Atlas, job: RenderJob) -> None:
    """Atlas-wide opacity and shading, then each --structure spec in order."""
    materials.set_shading(atlas.material, job.shading)
    materials.set_compositing(atlas.material, job.compositing)
    materials.set_edge_emphasis(atlas.material, job.edge)
    atlas.root[HEMISPHERE_PROP] = job.hemisphere or ""
    table = {s.label: s for s in atlas.manifest.structures}
    for label, obj in atlas.structures.items():
        set_structure_look(
            obj,
            color_srgb=table[label].color,
            alpha=job.opacity,
            unit_distance_mm=job_unit_distance(atlas, job),
            visible=True,
            clipped=True,
            display=job.look,
            surface_alpha=job.surface_opacity,
        )
    for spec in job.structures:
        selected = structures_matching(atlas, spec.selector)
        if not selected:
            hint = did_you_mean(atlas.manifest, spec.selector)
            raise ArgumentError(f"--structure {spec.selector!r} matches no structure{hint}")
        for obj in selected:
            set_structure_look(
                obj, color_srgb=spec.color, alpha=spec.alpha, visible=spec.visible,
                clipped=spec.clipped, display=spec.display, surface_alpha=spec.surface_alpha,
            )  # fmt: skip


def apply_clips(atlas: Atlas, job: RenderJob) -> None:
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


def job_camera(atlas: Atlas, job: RenderJob) -> VtkCamera | None:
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
    try:
        return VtkCamera(position, focal, up, job.camera_view_angle)
    except ValueError as exc:  # the focal point defaulted to the atlas centre
        raise ArgumentError(f"{exc} (the focal point is the atlas centre)") from None


def place_camera(scene: Any, atlas: Atlas, cam: VtkCamera | None, steady: bool = False) -> Any:
    """Set the VTK camera, or (``cam`` None) the seed's oblique view framing what the render
    shows: the visible structures, cut by the clips (:mod:`.framing`), centred and filling the
    frame; the whole atlas where nothing is visible, or where the camera must stay ``steady``
    (the frames of an animation, whose clips and visibility change from frame to frame)."""
    lo, hi = atlas.bounds_mm()
    if cam is None and not steady:
        direction = np.subtract(SEED_CAMERA.position, SEED_CAMERA.focal_point)
        r = scene.render
        aspect = (r.resolution_x * r.pixel_aspect_x) / (r.resolution_y * r.pixel_aspect_y)
        cam = visible_camera(atlas, direction, SEED_CAMERA.view_up, SEED_CAMERA.view_angle_deg,
                             aspect)  # fmt: skip
    if cam is None:
        return frame_bounds_camera(scene, lo, hi, atlas.atlas_to_world)
    return set_vtk_camera(scene, cam, atlas.atlas_to_world, bounds_mm=(lo, hi))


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

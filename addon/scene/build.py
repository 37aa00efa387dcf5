"""Turn render jobs into a Blender scene and images: atlas, looks, clips, camera, settings.

:func:`prepare_render` is the one render setup of the command line (:func:`build_scene`) and
the add-on's *Render* operator (with :func:`panel_render_settings`); :func:`render_jobs` runs a
batch, each job in a scene holding its own atlas only.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...convert.errors import ArgumentError
from ...convert.manifest import is_atlas_folder
from ..plan.jobs import RenderJob, RenderSettings, image_paths
from ..plan.presets import RenderPreset
from ..plan.views import standard_view
from ..render.settings import configure_render
from . import atlas as atlas_mod
from . import clip, surfaces
from . import volume_material as materials
from .camera import VtkCamera, frame_bounds_camera, set_vtk_camera

__all__ = [
    "apply_clips",
    "apply_looks",
    "build_scene",
    "camera_as_vtk",
    "ensure_default_light",
    "job_camera",
    "panel_properties",
    "panel_render_settings",
    "place_camera",
    "prepare_render",
    "render_jobs",
    "save_blend",
    "store_panel_state",
]

Report = Callable[[str], None]


def _silent(line: str) -> None:
    """A report that shows nothing."""


def apply_looks(atlas: atlas_mod.Atlas, job: RenderJob) -> None:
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
            display=job.look,
            surface_alpha=job.surface_opacity,
        )
    for spec in job.structures:
        selected = atlas_mod.structures_matching(atlas, spec.selector)
        if not selected:
            raise ArgumentError(f"--structure {spec.selector!r} matches no structure")
        for obj in selected:
            materials.set_structure_look(
                obj, color_srgb=spec.color, alpha=spec.alpha, visible=spec.visible,
                clipped=spec.clipped, display=spec.display, surface_alpha=spec.surface_alpha,
            )  # fmt: skip


def apply_clips(atlas: atlas_mod.Atlas, job: RenderJob) -> None:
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


def job_camera(atlas: atlas_mod.Atlas, job: RenderJob) -> VtkCamera | None:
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


def place_camera(scene: Any, atlas: atlas_mod.Atlas, cam: VtkCamera | None) -> Any:
    """Set the VTK camera, or a camera framing the whole atlas."""
    lo, hi = atlas.bounds_mm()
    if cam is None:
        return frame_bounds_camera(scene, lo, hi, atlas.atlas_to_world)
    return set_vtk_camera(scene, cam, atlas.atlas_to_world, bounds_mm=(lo, hi))


def build_scene(
    job: RenderJob, scene: Any | None = None, loaded: dict | None = None, report: Report = _silent
) -> atlas_mod.Atlas:
    """Load (or reuse) the job's atlas and set looks, clips and render settings.

    ``loaded`` caches atlases between jobs of one batch: an atlas of another source is
    removed from the scene first, so each job renders (and saves) its own atlas only.
    """
    import bpy

    scene = scene or bpy.data.scenes[0]
    key = (str(job.source.resolve()), str(job.colors))
    loaded = {} if loaded is None else loaded
    for other in [k for k in loaded if k != key]:
        atlas_mod.remove_atlas(loaded.pop(other).folder)
    atlas = loaded.get(key)
    if atlas is None:
        atlas = loaded[key] = _load(job, scene, report)
    apply_looks(atlas, job)
    surfaces.ensure_surfaces(atlas.root, progress=report)  # where shown as surface or both
    apply_clips(atlas, job)
    prepare_render(scene, job.render_settings, apply_preset=True, keep_world=False)
    surfaces.prepare_scene(scene, atlas.root)
    return atlas


def _load(job: RenderJob, scene: Any, report: Report) -> atlas_mod.Atlas:
    """The job's atlas; a label field is converted into the cache first, saying so."""
    if is_atlas_folder(job.source):
        return atlas_mod.load_atlas(job.source, scene=scene)
    from ...convert.progress import terminal_progress

    folder = atlas_mod.cache_folder(job.source, job.colors)
    if not is_atlas_folder(folder):
        report(f"converting {job.source.name} into the cache {folder} (once per file)")
        atlas_mod.cached_conversion(
            job.source, job.colors, progress=terminal_progress("converting")
        )
    return atlas_mod.load_atlas(folder, scene=scene, name=atlas_mod.stem(job.source))


def prepare_render(
    scene: Any, settings: RenderSettings, *, apply_preset: bool, keep_world: bool
) -> RenderPreset:
    """The one render setup: :func:`.render_settings.configure_render`, and a sun light for
    lit shading where the scene has no light. Returns the preset row in effect."""
    applied = configure_render(scene, settings, apply_preset=apply_preset, keep_world=keep_world)
    if settings.lit:
        ensure_default_light(scene)
    return applied


def panel_render_settings(scene: Any, root: Any | None) -> RenderSettings:
    """The render settings the panel shows (``scene.label_volumes``) for the atlas ``root``:
    preset, size, background, film; shading and compositing from the atlas itself."""
    s = scene.label_volumes
    material = atlas_mod.atlas_material_of(root) if root is not None else None
    compositing = (
        "linear" if material is None else str(material.get(materials.COMPOSITING_PROP, "linear"))
    )
    transparent = bool(s.transparent)
    return RenderSettings(
        preset=s.render_preset,
        size=(int(s.render_size[0]), int(s.render_size[1])),
        background=None if transparent else tuple(float(c) for c in s.background),
        transparent=transparent,
        lit=root is not None and root.label_volumes.shading == "lit",
        compositing=compositing,
    )


def store_panel_state(scene: Any, atlas: atlas_mod.Atlas, job: RenderJob) -> None:
    """Make the scene open ready to edit: the panel shows the atlas and its structure list,
    and its render settings are the job's, so *Render* renders what the job rendered."""
    from ..properties import groups as properties

    properties.populate(atlas.root, atlas.manifest)
    s = scene.label_volumes
    s.atlas = atlas.root
    s.render_preset = job.preset
    s.render_size = job.size
    s.background = job.background
    s.transparent = job.transparent
    s.render_path = str(image_paths(job)[-1])  # the view the saved camera shows


@contextlib.contextmanager
def panel_properties() -> Iterator[None]:
    """The add-on's properties registered for the block (where they are not already), so that
    a saved scene carries the panel's state."""
    import bpy

    if hasattr(bpy.types.Scene, "label_volumes"):
        yield
        return
    from ..properties import groups as properties

    for cls in properties.classes:
        bpy.utils.register_class(cls)
    properties.on_register()
    try:
        yield
    finally:
        properties.on_unregister()
        for cls in reversed(properties.classes):
            bpy.utils.unregister_class(cls)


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


def render_jobs(jobs: list[RenderJob], report: Report = _silent) -> list[Path]:
    """Render every image of every job in this Blender session; returns the images written.

    Each job's scene holds its own atlas only; ``--save-blend`` files open with the panel's
    state (see :func:`store_panel_state`). The one render loop is
    :func:`.frame_render.render_frames` (animation frames rendered before with the same
    settings are skipped).
    """
    from ..plan.frames import batch_frames
    from ..render.frame_loop import render_frames

    return render_frames(batch_frames(jobs), report=report)


def save_blend(path: Path) -> None:
    """Save the open file as ``path`` without Blender's ``Info: Saved as ...`` line.

    Blender prints an operator's reports through Python's ``sys.stdout``, which
    :func:`.render_cli.hidden_output` leaves writing; callers say what they save themselves.
    """
    import bpy

    with contextlib.redirect_stdout(io.StringIO()):
        bpy.ops.wm.save_as_mainfile(filepath=str(Path(path).resolve()), check_existing=False)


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

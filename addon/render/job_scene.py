"""A render job's whole scene: its atlas loaded (a label field converted into the cache once),
its looks, clips, surfaces and render settings.

:func:`prepare_render` is the one render setup of the command line (:func:`build_scene`) and
of the add-on's *Render* operator (with :func:`panel_render_settings`); the atlases' volumes
render as one combined volume each, in the command line's scene from :func:`build_scene` on,
in the panel's within :func:`combined_volumes` only.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from ...convert.cache import convert_into_cache
from ...convert.manifest import is_atlas_folder
from ...convert.progress import Say, say_nothing
from ..image.overlays import Overlays, frame_overlays
from ..image.shapes import hex_color
from ..plan.checks import check_figure
from ..plan.jobs import DEFAULT_DEVICE, RenderJob, RenderSettings
from ..plan.presets import RenderPreset
from ..properties.figure import figure_values
from ..scene import atlas as atlas_mod
from ..scene import objects, surfaces
from ..scene import volume_material as materials
from ..scene.build import apply_clips, apply_looks, ensure_default_light
from ..scene.camera import camera_as_vtk
from ..scene.combined.volume import Volumes, discard_combined, prepare_volumes
from ..scene.userdata.apply import apply_user_data
from .device import DEVICE_PROP
from .settings import configure_render

DEVICE_SAID_PROP = "lv_device_said"  # on the scene: the device line last said

__all__ = [
    "build_scene",
    "combined_volumes",
    "job_volumes",
    "panel_overlays",
    "panel_render_settings",
    "prepare_render",
]


def build_scene(
    job: RenderJob,
    scene: Any | None = None,
    loaded: dict | None = None,
    say: Say = say_nothing,
    *,
    volumes: bool = True,
) -> atlas_mod.Atlas:
    """Load (or reuse) the job's atlas and set looks, clips and render settings.

    ``loaded`` caches atlases between jobs of one batch: an atlas of another source is
    removed from the scene first, so each job renders (and saves) its own atlas only.
    ``volumes`` False leaves choosing how the volumes render and preparing the surfaces
    (:func:`job_volumes`) to the caller, once the camera is placed: the combined volume's
    detail follows the camera.
    """
    import bpy

    scene = scene or bpy.data.scenes[0]
    key = (str(job.source.resolve()), str(job.colors))
    loaded = {} if loaded is None else loaded
    for other in [k for k in loaded if k != key]:
        atlas_mod.remove_atlas(loaded.pop(other).folder)
    atlas = loaded.get(key)
    if atlas is None:
        atlas = loaded[key] = _load(job, scene, say)
    atlas_mod.show_time_point(scene, atlas, job.time or 0)  # a series: the frame it reads
    apply_looks(atlas, job)
    surfaces.ensure_surfaces(atlas.root, say=say)  # where shown as surface or both
    apply_clips(atlas, job)
    apply_user_data(atlas, job, say)  # points and neurons (issue 20)
    prepare_render(scene, job.render_settings, apply_preset=True, keep_world=False)
    _tell_device(scene, job, say)
    if volumes:
        job_volumes(scene, job, say)
    return atlas


def job_volumes(scene: Any, job: RenderJob, say: Say = say_nothing) -> list[Volumes]:
    """How each atlas of the job's scene renders its volumes, chosen (and the combined grids
    built or found) for the camera as placed now; lit shading path-traced where needed."""
    volumes = prepare_volumes(scene, say)  # the command line's own scene: nothing to give back
    trace_where_needed(scene, job.render_settings, volumes, apply_preset=True, keep_world=False)
    for root in objects.atlas_roots(scene):  # after the settings: the bounces surfaces need
        surfaces.prepare_scene(scene, root)
    return volumes


def _load(job: RenderJob, scene: Any, say: Say) -> atlas_mod.Atlas:
    """The job's atlas; a label field is converted into the cache first, saying so."""
    if is_atlas_folder(job.source):
        return atlas_mod.load_atlas(job.source, scene=scene)
    folder = convert_into_cache(job.source, job.colors, say)
    return atlas_mod.load_atlas(folder, scene=scene, name=atlas_mod.stem(job.source))


def _tell_device(scene: Any, job: RenderJob, say: Say) -> None:
    """Say which device renders (once per scene) where the job let Label Volumes choose."""
    line = scene.get(DEVICE_PROP)
    if job.device != DEFAULT_DEVICE and line and scene.get(DEVICE_SAID_PROP) != line:
        say(line)
        scene[DEVICE_SAID_PROP] = line


def prepare_render(
    scene: Any, settings: RenderSettings, *, apply_preset: bool, keep_world: bool
) -> RenderPreset:
    """The one render setup: :func:`.settings.configure_render`, and a sun light for
    lit shading where the scene has no light. Returns the preset row in effect."""
    applied = configure_render(scene, settings, apply_preset=apply_preset, keep_world=keep_world)
    if settings.lit:
        ensure_default_light(scene)
    return applied


def trace_where_needed(
    scene: Any,
    settings: RenderSettings,
    volumes: list[Volumes],
    *,
    apply_preset: bool,
    keep_world: bool,
) -> bool:
    """Lit shading path-traced (the render set up as ``lit-traced``) where an atlas's lit
    volumes could not have a light grid (``Volumes.traced`` says why, in its line); True
    where that happened."""
    if settings.shading != "lit" or not any(v.traced for v in volumes):
        return False
    traced = replace(settings, shading="lit-traced")
    prepare_render(scene, traced, apply_preset=apply_preset, keep_world=keep_world)
    return True


@contextlib.contextmanager
def combined_volumes(
    scene: Any,
    say: Say = say_nothing,
    settings: RenderSettings | None = None,
    *,
    apply_preset: bool = False,
) -> Iterator[None]:
    """Within: each atlas of ``scene`` renders its volumes as one combined volume where its
    look allows (grids built, or found in the render cache, for the look as it is now; see
    :mod:`..scene.combined.volume`). On leaving, the combined volumes are removed again and
    the structures render as their own objects: a scene the user keeps (the panel's) never
    holds a combined volume that a later edit would leave stale for Blender's own render or
    a saved file. With ``settings`` (the render's, as prepared with ``apply_preset``), lit
    shading is path-traced where some atlas needs it (:func:`trace_where_needed`)."""
    try:
        volumes = prepare_volumes(scene, say)
        if settings is not None:
            trace_where_needed(scene, settings, volumes, apply_preset=apply_preset, keep_world=True)
        yield
    finally:
        for root in objects.atlas_roots(scene):
            discard_combined(root)


def panel_render_settings(scene: Any, root: Any | None) -> RenderSettings:
    """The render settings the panel shows (``scene.label_volumes``) for the atlas ``root``:
    preset, size, background, film; shading and compositing from the atlases.

    One set of settings renders every atlas in the scene, so they serve each one that shows,
    whichever the panel has chosen: lit (the preset's lit samples, denoising and bounces, and
    a light) where any visible atlas is lit; compositing from ``root`` where it shows, else
    from the first atlas that does.
    """
    s = scene.label_volumes
    shown = _visible_roots(scene)
    lead = root if root in shown or not shown else shown[0]
    material = objects.atlas_material_of(lead) if lead is not None else None
    compositing = (
        "linear" if material is None else str(material.get(materials.COMPOSITING_PROP, "linear"))
    )
    transparent = bool(s.transparent)
    return RenderSettings(
        preset=s.render_preset,
        size=(int(s.render_size[0]), int(s.render_size[1])),
        device=str(s.render_device),
        background=None if transparent else tuple(float(c) for c in s.background),
        transparent=transparent,
        shading=_shading_of(shown),
        compositing=compositing,
    )


def _shading_of(shown: list[Any]) -> str:
    """The one shading of the settings for the atlases ``shown``: lit-traced where any is,
    else lit where any is, else emission."""
    modes = {r.label_volumes.shading for r in shown}
    return next((m for m in ("lit-traced", "lit") if m in modes), "emission")


def _visible_roots(scene: Any) -> list[Any]:
    """The atlas roots in ``scene`` with a structure a render shows (volume or surface)."""
    return [
        r for r in objects.atlas_roots(scene)
        if any(surfaces.structure_visible(o) for o in objects.structure_objects(r).values())
    ]  # fmt: skip


def panel_overlays(scene: Any, root: Any | None, path: Path) -> Overlays | None:
    """The overlays the panel's figure settings ask for on a render of ``scene`` to ``path``
    (None: none asked for, or no atlas): through the scene's camera, the legend listing the
    structures as the panel shows them (visible ones, in their edited colours). Raises
    ArgumentError (one line) where the overlays cannot be drawn (not a PNG, a shared corner)."""
    values = figure_values(scene.label_volumes.figure)
    if not values or root is None or scene.camera is None:
        return None
    atlas = atlas_mod.atlas_from_root(root)
    wanted = panel_render_settings(scene, root)
    job = RenderJob(source=atlas.folder, output=path, size=wanted.size,
                    transparent=wanted.transparent)  # fmt: skip
    if wanted.background is not None:
        job.background = wanted.background
    for key, value in values.items():
        setattr(job, key, value)
    check_figure(job, "Figure")
    items = root.label_volumes.structures
    shown = {int(i.label): hex_color(i.color) for i in items if i.visible and not i.is_group}
    return frame_overlays(job, atlas.manifest, camera_as_vtk(scene, atlas), shown)

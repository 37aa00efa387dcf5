"""A render job's whole scene: its atlas loaded (a label field converted into the cache once),
its looks, clips, surfaces and render settings.

:func:`prepare_render` is the one render setup of the command line (:func:`build_scene`) and
of the add-on's *Render* operator (with :func:`panel_render_settings`).
"""

from __future__ import annotations

from typing import Any

from ...convert.cache import convert_into_cache
from ...convert.manifest import is_atlas_folder
from ...convert.progress import Say, say_nothing
from ..plan.jobs import RenderJob, RenderSettings
from ..plan.presets import RenderPreset
from ..scene import atlas as atlas_mod
from ..scene import objects, surfaces
from ..scene import volume_material as materials
from ..scene.build import apply_clips, apply_looks, ensure_default_light
from .settings import configure_render

__all__ = ["build_scene", "panel_render_settings", "prepare_render"]


def build_scene(
    job: RenderJob, scene: Any | None = None, loaded: dict | None = None, say: Say = say_nothing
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
        atlas = loaded[key] = _load(job, scene, say)
    apply_looks(atlas, job)
    surfaces.ensure_surfaces(atlas.root, say=say)  # where shown as surface or both
    apply_clips(atlas, job)
    prepare_render(scene, job.render_settings, apply_preset=True, keep_world=False)
    surfaces.prepare_scene(scene, atlas.root)
    return atlas


def _load(job: RenderJob, scene: Any, say: Say) -> atlas_mod.Atlas:
    """The job's atlas; a label field is converted into the cache first, saying so."""
    if is_atlas_folder(job.source):
        return atlas_mod.load_atlas(job.source, scene=scene)
    folder = convert_into_cache(job.source, job.colors, say)
    return atlas_mod.load_atlas(folder, scene=scene, name=atlas_mod.stem(job.source))


def prepare_render(
    scene: Any, settings: RenderSettings, *, apply_preset: bool, keep_world: bool
) -> RenderPreset:
    """The one render setup: :func:`.settings.configure_render`, and a sun light for
    lit shading where the scene has no light. Returns the preset row in effect."""
    applied = configure_render(scene, settings, apply_preset=apply_preset, keep_world=keep_world)
    if settings.lit:
        ensure_default_light(scene)
    return applied


def panel_render_settings(scene: Any, root: Any | None) -> RenderSettings:
    """The render settings the panel shows (``scene.label_volumes``) for the atlas ``root``:
    preset, size, background, film; shading and compositing from the atlas itself."""
    s = scene.label_volumes
    material = objects.atlas_material_of(root) if root is not None else None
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

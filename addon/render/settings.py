"""Cycles render settings for label volumes (a still is rendered by :mod:`.still`).

:func:`configure_render` sets a scene up for Cycles from :class:`..plan.jobs.RenderSettings`: the
image size, film and neutral colour management (Standard, look None, exposure 0, gamma 1) always;
the device (:mod:`.device`) and the preset's sampling (biased ray marching, ``volume_biased``:
Cycles 5.0's default null-scattering integrator is far slower and noisier for
emission-absorption, bounces, filter) only where asked for; the world Background at the
requested display colour (converted to scene-linear) unless the user's own world is to be
kept. Everything is checked before the scene is touched. The presets and the measurements
behind them live in :mod:`..plan.presets`.
"""

from __future__ import annotations

import contextlib
from dataclasses import replace
from typing import Any

from ...convert.colors import srgb_to_linear
from ...convert.errors import RenderError
from ..plan.jobs import DEFAULT_DEVICE, RenderSettings
from ..plan.output_paths import image_format
from ..plan.presets import BOUNCES, PRESETS, RenderPreset
from .device import use_device

__all__ = [
    "APPLIED_PRESET_PROP",
    "PRESETS",
    "RenderError",
    "RenderPreset",
    "RenderSettings",
    "applied_preset",
    "configure_render",
    "denoising_available",
    "image_format",
    "is_plain_world",
    "preset_pending",
    "set_world_color",
]

#: On the scene: which preset (and shading) :func:`configure_render` last applied, e.g.
#: ``"final:emission"``. Saved with the .blend, so a reopened scene knows its settings are ours.
APPLIED_PRESET_PROP = "lv_applied_preset"


def denoising_available() -> bool:
    """Whether this Cycles build has OpenImageDenoise (the CPU denoiser)."""
    try:
        import _cycles  # Cycles' own module, present wherever Cycles is

        return bool(getattr(_cycles, "with_openimagedenoise", False))
    except ImportError:
        return False


def set_world_color(
    scene: Any, color: tuple[float, float, float], *, display_values: bool = False
) -> None:
    """Make the scene's world a plain Background of display (sRGB 0..1) ``color``, strength 1.

    Cycles reads the world from its node tree (not ``world.color``); the colour is converted
    to scene-linear with :func:`...convert.colors.srgb_to_linear`. Creates the world (named
    "Label Volumes World") and its nodes when missing.
    """
    import bpy

    world = scene.world
    if world is None:
        world = bpy.data.worlds.new("Label Volumes World")
        scene.world = world
    if world.node_tree is None:  # Blender < 5 (5.0 always has the tree; use_nodes is deprecated)
        world.use_nodes = True
    tree = world.node_tree
    out = next(
        (n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output),
        None,
    ) or next((n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"), None)
    if out is None:
        out = tree.nodes.new("ShaderNodeOutputWorld")
    links = out.inputs["Surface"].links
    bg = (
        links[0].from_node
        if links and links[0].from_node.bl_idname == "ShaderNodeBackground"
        else None
    )
    if bg is None:
        bg = next((n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground"), None)
        if bg is None:
            bg = tree.nodes.new("ShaderNodeBackground")
        tree.links.new(bg.outputs["Background"], out.inputs["Surface"])
    for sock in bg.inputs:
        for link in list(sock.links):
            tree.links.remove(link)
    rgb = tuple(float(c) for c in color[:3])
    lin = rgb if display_values else srgb_to_linear(rgb)
    bg.inputs["Color"].default_value = (*lin, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    world.color = lin  # for the viewport's solid mode; Cycles ignores it


def _preset_key(settings: RenderSettings) -> str:
    return f"{settings.preset}:{settings.shading}"


def applied_preset(scene: Any) -> str | None:
    """The preset and shading last applied to ``scene`` (``"draft:lit"``), or None."""
    value = scene.get(APPLIED_PRESET_PROP)
    return None if value is None else str(value)


def preset_pending(scene: Any, settings: RenderSettings) -> bool:
    """Whether ``settings``' preset still has to be applied: the scene never had one (it is
    new to Label Volumes), or another preset or shading was applied last.

    Once applied, the scene's Cycles settings are the user's: a render with the same preset
    keeps whatever they changed (``configure_render(..., apply_preset=preset_pending(...))``).
    """
    return applied_preset(scene) != _preset_key(settings)


def is_plain_world(world: Any) -> bool:
    """Whether ``world`` is missing or just a Background node with nothing linked into it,
    i.e. recolouring it loses nothing the user built (a sky, an HDRI, a gradient)."""
    if world is None or world.node_tree is None:
        return True
    tree = world.node_tree
    outputs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"]
    if not outputs:
        return True
    for out in outputs:
        for sock in out.inputs:
            for link in sock.links:
                node = link.from_node
                if node.bl_idname != "ShaderNodeBackground" or any(
                    i.is_linked for i in node.inputs
                ):
                    return False
    return True


def configure_render(
    scene: Any,
    settings: RenderSettings | None = None,
    *,
    apply_preset: bool = True,
    keep_world: bool = False,
) -> RenderPreset:
    """Set ``scene`` up for Cycles renders of label volumes; returns the preset row in effect.

    ``settings`` (default :class:`..plan.jobs.RenderSettings()`) is checked first: a bad value
    raises :class:`ArgumentError` and leaves the scene untouched. Then, always: Cycles, the
    size at 100 %, the film (transparent or not), neutral colour management so that label
    colours come out as written (``display`` compositing writes the film Raw), RGBA output for
    a transparent film, and ``settings.samples``/``threads`` where given.

    * ``apply_preset``: also set the device (``settings.device``, :mod:`.device`; another
      device than the default is set in any case) and the preset's sampling (samples,
      denoising, biased ray marching and its step rate, bounces for the shading, pixel
      filter, seed, 8-bit PNG output for plain F12 renders) and record it
      on the scene (:func:`applied_preset`). False keeps the scene's own Cycles settings (a
      user's 64 samples stay 64); see :func:`preset_pending`.
    * ``keep_world``: keep a world node tree the user built (:func:`is_plain_world` is False)
      as it is; a missing or plain world still gets ``settings.background``. False makes the
      world a plain Background of that colour. ``background=None`` never touches the world.
    """
    settings = RenderSettings() if settings is None else settings
    settings.check()
    p = _preset_in_effect(settings)
    _set_image(scene.render, settings, apply_preset)
    if apply_preset or settings.device != DEFAULT_DEVICE:  # the device, as the preset's once
        use_device(scene, settings.device)
    if apply_preset:
        _apply_preset(scene, p, settings)
    else:
        if settings.samples is not None:
            scene.cycles.samples = p.samples
        if settings.denoise is not None:
            scene.cycles.use_denoising = p.use_denoising
    _set_colour_management(scene, settings)
    _set_output(scene.render.image_settings, settings, apply_preset)
    if settings.background is not None and not (keep_world and not is_plain_world(scene.world)):
        set_world_color(
            scene, settings.background, display_values=settings.compositing == "display"
        )
    return p


def _preset_in_effect(settings: RenderSettings) -> RenderPreset:
    """The preset row with the settings' own samples and denoising (and lit shading's)."""
    p = PRESETS[settings.preset]
    if settings.traced:
        p = replace(p, samples=p.lit_samples, use_denoising=True)
    if settings.samples is not None:
        p = replace(p, samples=int(settings.samples))
    if settings.denoise is not None:
        p = replace(p, use_denoising=bool(settings.denoise))
    if p.use_denoising and not denoising_available():
        p = replace(p, use_denoising=False)
    return p


#: Image metadata Blender would write that changes from run to run (the file name too: a
#: render is written to a hidden temporary of a new name each time): left out, so that the
#: same render gives the same bytes (checksum-based pipelines), not only the same pixels.
#: Cycles' own times and a TIFF's date, which no setting leaves out, are taken out of the
#: written file (:mod:`..image.metadata`).
UNSTABLE_STAMPS = ("date", "time", "render_time", "memory", "hostname", "filename")


def _set_image(render: Any, settings: RenderSettings, apply_preset: bool) -> None:
    """Cycles, the image size at 100 %, the film, the threads, no metadata that changes
    between runs (:data:`UNSTABLE_STAMPS`)."""
    for stamp in UNSTABLE_STAMPS:
        setattr(render, f"use_stamp_{stamp}", False)
    render.engine = "CYCLES"
    render.resolution_x, render.resolution_y = (int(v) for v in settings.size)
    render.resolution_percentage = 100
    render.pixel_aspect_x = 1.0
    render.pixel_aspect_y = 1.0
    render.film_transparent = bool(settings.transparent)
    render.use_border = False
    if settings.threads is not None:
        render.threads_mode = "FIXED"
        render.threads = int(settings.threads)
    elif apply_preset:
        render.threads_mode = "AUTO"


def _set_colour_management(scene: Any, settings: RenderSettings) -> None:
    """Neutral colour management, so that label colours come out as written."""
    view = scene.view_settings
    # display: the shader already blends sRGB numbers (materials.set_compositing); write them
    # without applying the sRGB curve a second time
    view.view_transform = "Raw" if settings.compositing == "display" else "Standard"
    view.look = "None"
    view.exposure = 0.0
    view.gamma = 1.0
    view.use_curve_mapping = False
    scene.display_settings.display_device = "sRGB"
    scene.sequencer_colorspace_settings.name = "sRGB"


def _set_output(img: Any, settings: RenderSettings, apply_preset: bool) -> None:
    """8-bit PNG output for plain F12 renders (with a preset), RGBA for a transparent film."""
    if apply_preset:
        img.file_format = "PNG"
        img.color_depth = "8"
        img.compression = 15
    with contextlib.suppress(AttributeError, TypeError):  # JPEG has no RGBA
        img.color_mode = "RGBA" if settings.transparent else "RGB"
    with contextlib.suppress(AttributeError, TypeError):
        img.color_management = "FOLLOW_SCENE"


def _apply_preset(scene: Any, p: RenderPreset, settings: RenderSettings) -> None:
    cy = scene.cycles
    cy.samples = p.samples
    cy.use_adaptive_sampling = p.use_adaptive_sampling
    if p.use_adaptive_sampling:
        cy.adaptive_threshold = p.adaptive_threshold
    cy.use_denoising = p.use_denoising
    if p.use_denoising:
        cy.denoiser = "OPENIMAGEDENOISE"
        # Volumes give the denoiser no meaningful albedo or normal (emission mode's albedo is
        # black): with those guide passes OIDN tinted flat white backgrounds by up to 16/255
        # near the image corners (measured, 64 px); colour alone keeps them within 1/255.
        cy.denoising_input_passes = "RGB"
    cy.volume_biased = True
    cy.volume_step_rate = p.volume_step_rate
    cy.volume_max_steps = p.volume_max_steps
    for key, value in BOUNCES[settings.traced].items():
        setattr(cy, key, value)
    cy.pixel_filter_type = p.pixel_filter_type
    cy.filter_width = p.filter_width
    cy.seed = 0
    cy.use_animated_seed = False
    scene[APPLIED_PRESET_PROP] = _preset_key(settings)

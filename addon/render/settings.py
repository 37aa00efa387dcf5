"""Cycles render settings for label volumes, and a safe way to render a still.

:func:`configure_render` sets a scene up for Cycles from :class:`.jobs.RenderSettings`: the
image size, film and neutral colour management (Standard, look None, exposure 0, gamma 1) always;
the preset's sampling (CPU, biased ray marching, ``volume_biased``: Cycles 5.0's default
null-scattering integrator is far slower and noisier for emission-absorption, bounces, filter)
only where asked for; the world Background at the requested display colour (converted to
scene-linear) unless the user's own world is to be kept. Everything is checked before the scene
is touched. :func:`render_still` renders to a file atomically, in the format its extension
names. The presets and the measurements behind them live in :mod:`.presets`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from ...convert.colors import srgb_to_linear
from ...convert.errors import RenderError
from ..plan.jobs import RenderSettings
from ..plan.output_paths import ImageFormat, image_format
from ..plan.presets import BOUNCES, PRESETS, RenderPreset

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
    "render_still",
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
    to scene-linear with :func:`..convert.colors.srgb_to_linear`. Creates the world (named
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
    return f"{settings.preset}:{'lit' if settings.lit else 'emission'}"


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

    ``settings`` (default :class:`.jobs.RenderSettings()`) is checked first: a bad value
    raises :class:`ArgumentError` and leaves the scene untouched. Then, always: Cycles, the
    size at 100 %, the film (transparent or not), neutral colour management so that label
    colours come out as written (``display`` compositing writes the film Raw), RGBA output for
    a transparent film, and ``settings.samples``/``threads`` where given.

    * ``apply_preset``: also set the preset's sampling (CPU, samples, denoising, biased ray
      marching and its step rate, bounces for the shading, pixel filter, seed, 8-bit PNG
      output for plain F12 renders) and record it
      on the scene (:func:`applied_preset`). False keeps the scene's own Cycles settings (a
      user's 64 samples stay 64); see :func:`preset_pending`.
    * ``keep_world``: keep a world node tree the user built (:func:`is_plain_world` is False)
      as it is; a missing or plain world still gets ``settings.background``. False makes the
      world a plain Background of that colour. ``background=None`` never touches the world.
    """
    settings = RenderSettings() if settings is None else settings
    settings.check()
    p = PRESETS[settings.preset]
    if settings.lit:
        p = replace(p, samples=p.lit_samples, use_denoising=True)
    if settings.samples is not None:
        p = replace(p, samples=int(settings.samples))
    if settings.denoise is not None:
        p = replace(p, use_denoising=bool(settings.denoise))
    if p.use_denoising and not denoising_available():
        p = replace(p, use_denoising=False)

    render = scene.render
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

    cy = scene.cycles
    if apply_preset:
        _apply_preset(scene, p, settings)
    else:
        if settings.samples is not None:
            cy.samples = p.samples
        if settings.denoise is not None:
            cy.use_denoising = p.use_denoising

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

    img = render.image_settings
    if apply_preset:
        img.file_format = "PNG"
        img.color_depth = "8"
        img.compression = 15
    with contextlib.suppress(AttributeError, TypeError):  # JPEG has no RGBA
        img.color_mode = "RGBA" if settings.transparent else "RGB"
    with contextlib.suppress(AttributeError, TypeError):
        img.color_management = "FOLLOW_SCENE"

    if settings.background is not None and not (keep_world and not is_plain_world(scene.world)):
        set_world_color(
            scene, settings.background, display_values=settings.compositing == "display"
        )
    return p


def _apply_preset(scene: Any, p: RenderPreset, settings: RenderSettings) -> None:
    cy = scene.cycles
    cy.device = "CPU"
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
    for key, value in BOUNCES[bool(settings.lit)].items():
        setattr(cy, key, value)
    cy.pixel_filter_type = p.pixel_filter_type
    cy.filter_width = p.filter_width
    cy.seed = 0
    cy.use_animated_seed = False
    scene[APPLIED_PRESET_PROP] = _preset_key(settings)


#: Pixels rendered beyond each edge of a denoised image and cut off afterwards:
#: OpenImageDenoise corrupts the 2-3 pixels at each image corner (measured: up to 26/255 on a
#: flat background, at every size from 64 to 256 px, whatever its quality or prefilter).
OVERSCAN_PX = 4


def render_still(scene: Any, path: str | os.PathLike[str], *, overscan: int | None = None) -> Path:
    """Render ``scene``'s current frame to ``path`` and return the path.

    The file format is the one the extension names (:data:`.output_paths.IMAGE_FORMATS`:
    PNG, JPEG, OpenEXR, TIFF; another extension raises :class:`ArgumentError`); the scene's
    own image settings are used where they already are of that format, and restored after.
    The path is taken literally: braces are not Blender 5's path templates.

    The image is rendered to a hidden temporary file in the destination folder, renamed into
    place once it is complete, so a failed render never leaves a half-written or
    stale-looking file; an existing file at ``path`` is replaced only on success. Raises
    :class:`RenderError` when the folder does not exist or is not writable, when the scene has
    no camera, or when Blender writes nothing. This is the one function in the add-on's
    library code that uses bpy.ops.

    ``overscan`` pixels (default :data:`OVERSCAN_PX` when denoising, else 0) are rendered
    around the image with the same camera geometry and cut off before the file is placed.
    """
    dest = Path(path).expanduser().resolve()
    fmt = image_format(dest)
    if overscan is None:
        overscan = OVERSCAN_PX if scene.cycles.use_denoising else 0
    folder = dest.parent
    if folder.exists() and not folder.is_dir():
        raise RenderError(f"cannot render to {dest}: {folder} is a file, not a folder")
    if not folder.is_dir():
        raise RenderError(f"cannot render to {dest}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RenderError(f"cannot render to {dest}: folder {folder} is not writable")
    if scene.camera is None:
        raise RenderError("cannot render: the scene has no camera (scene.camera is None)")
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{dest.stem}.", suffix=f".partial{dest.suffix}", dir=folder
        )
    except OSError as exc:
        raise RenderError(f"cannot render to {dest}: {exc}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    render = scene.render
    old = (render.filepath, render.use_file_extension)
    try:
        tmp.unlink()  # Blender must create the file itself: its existence then means success
        render.filepath = _literal(str(tmp))
        render.use_file_extension = False
        with _image_settings(scene, fmt), _overscanned(scene, overscan):
            result = _render_operator(scene)
        if "FINISHED" not in result or not tmp.is_file() or tmp.stat().st_size == 0:
            raise RenderError(f"Blender wrote no image for {dest} (render returned {result})")
        if overscan:
            _crop(tmp, overscan, fmt)
        os.replace(tmp, dest)
    except RenderError:
        raise
    except (RuntimeError, OSError) as exc:
        raise RenderError(f"rendering {dest} failed: {exc}") from exc
    finally:
        render.filepath, render.use_file_extension = old
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return dest


def _literal(path: str) -> str:
    """``path`` escaped for Blender 5's path templates: ``{`` and ``}`` are doubled."""
    return path.replace("{", "{{").replace("}", "}}")


@contextlib.contextmanager
def _image_settings(scene: Any, fmt: ImageFormat):
    """Write ``fmt`` for the duration; the scene's settings stay where they are of that format."""
    img = scene.render.image_settings
    if img.file_format == fmt.file_format:
        yield
        return
    saved = (img.file_format, img.color_mode, img.color_depth)
    try:
        img.file_format = fmt.file_format
        img.color_mode = "RGBA" if fmt.alpha and scene.render.film_transparent else "RGB"
        img.color_depth = fmt.color_depth
        yield
    finally:
        img.file_format = saved[0]
        img.color_mode, img.color_depth = saved[1:]


@contextlib.contextmanager
def _overscanned(scene: Any, margin: int):
    """Enlarge the image by ``margin`` pixels on every side, keeping every pixel where it was:
    the sensor (or orthographic scale) along the fitted axis grows with the pixel count."""
    if margin <= 0:
        yield
        return
    render, cam = scene.render, scene.camera.data
    width, height = render.resolution_x, render.resolution_y
    fit = cam.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width >= height else "VERTICAL"
    pixels = width if fit == "HORIZONTAL" else height
    k = (pixels + 2 * margin) / pixels
    sensor = "sensor_width" if fit == "HORIZONTAL" or cam.sensor_fit == "AUTO" else "sensor_height"
    saved = (getattr(cam, sensor), cam.ortho_scale, cam.shift_x, cam.shift_y, width, height)
    try:
        setattr(cam, sensor, saved[0] * k)
        cam.ortho_scale = saved[1] * k
        cam.shift_x, cam.shift_y = saved[2] / k, saved[3] / k
        render.resolution_x, render.resolution_y = width + 2 * margin, height + 2 * margin
        yield
    finally:
        setattr(cam, sensor, saved[0])
        cam.ortho_scale, cam.shift_x, cam.shift_y = saved[1:4]
        render.resolution_x, render.resolution_y = width, height


def _crop(path: Path, margin: int, fmt: ImageFormat) -> None:
    """Cut ``margin`` pixels off every side of the image file, in its own format (PNG bit for
    bit through :mod:`.png`, the others through Blender's image buffers)."""
    if fmt.file_format == "PNG":
        from .png import read_png, write_png

        try:
            image = read_png(path)
        except OSError as exc:
            raise RenderError(f"cannot read back the rendered image: {exc}") from exc
        write_png(path, image[margin:-margin, margin:-margin])
        return
    import imbuf

    image = imbuf.load(str(path))
    try:
        w, h = image.size
        image.crop((margin, margin), (w - margin - 1, h - margin - 1))
        imbuf.write(image, filepath=str(path))
    finally:
        image.free()


def _render_operator(scene: Any) -> set[str]:
    """Blender's render operator, writing the still to ``scene.render.filepath``."""
    import bpy

    return bpy.ops.render.render(write_still=True, scene=scene.name)

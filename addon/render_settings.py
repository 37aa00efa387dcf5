"""Cycles render settings for label volumes, and a safe way to render a still.

:func:`configure_render` sets a scene up for Cycles on the CPU with biased ray marching
(``volume_biased``; Cycles 5.0's default null-scattering integrator is far slower and noisier for
emission-absorption), neutral colour management (Standard, look None, exposure 0, gamma 1), the
world Background node at the requested display colour (converted to scene-linear) and 8-bit PNG
output. :func:`render_still` renders to a file atomically. Presets live in :data:`PRESETS`.

Measurements behind the presets: the seed scene (149 structures of the seed brain atlas, seed
camera, clip plane z <= 255.25, opacity 0.25 per mm, emission, white background), 400 x 400,
box filter, bpy 5.0.1 on 2 CPU cores shared with other jobs (times are single renders inside
one warm process, +-15 %; 21 % of the image is brain). RMSE in 8-bit sRGB levels over the
whole image (inside the silhouette in brackets) against a reference of the same scene: biased
ray marching at step rate 0.25 (max steps 4096), 2 x 16 samples with seeds 0 and 1 averaged
(566 s under load); its own noise, RMSE(half A, half B) / 2, is 0.34 (0.74). Why not an unbiased
reference: Cycles 5.0's unbiased (null-scattering) volumes spend about 6 s *per volume object*
preparing before the first sample, whatever the resolution (1, 4, 8 structures at 32 px, 1 spp:
6.4, 25.0, 50.6 s under load; 3.5 s per structure in a quieter run), i.e. 9-15 min for this
scene per render. ``benchmarks/render.py`` checks on a 4-structure part of the scene that
unbiased renders converge to the biased reference without a plateau (RMSE 4.18, 2.90, 1.78,
1.07, 0.69 at 1, 4, 16, 64, 256 spp, 200 px): its bias is below 0.7.

=========  =======  =======  ========  ============  ==================================
step rate  samples  denoise  time (s)  RMSE /255     notes
=========  =======  =======  ========  ============  ==================================
4          1        no       2.1       3.49 (7.57)   <- draft
4          1        OIDN     2.8       2.03 (4.38)
4          2        no       4.0       2.60 (5.64)
4          4        no       6.7       1.72 (3.74)
2          1        no       2.4       2.16 (4.69)
2          1        OIDN     2.6       1.50 (3.24)   <- final
2          2        OIDN     5.0       1.44 (3.10)
2          4        OIDN     9.1       1.04 (2.21)
2          8        OIDN     16.4      0.72 (1.52)
1          1        no       3.2       1.75 (3.80)
1          1        OIDN     3.4       1.36 (2.94)
1          2        no       6.2       1.72 (3.74)
1          2        OIDN     6.5       1.38 (2.98)
1          4        no       11.6      1.06 (2.29)
1          4        OIDN     11.9      0.95 (2.02)
1          8        OIDN     23.0      0.63 (1.31)   (old final was 16 spp: 98 s)
0.5        1        OIDN     5.1       1.30 (2.80)
0.5        2        OIDN     9.7       1.36 (2.93)
0.5        4        no       18.0      1.01 (2.19)
=========  =======  =======  ========  ============  ==================================

Without denoising: rate 2 at 2, 4, 8 spp 1.90, 1.19, 0.75; rate 0.5 at 1 and 2 spp 1.62, 1.67.
Pixel filter (rate 1, 1 spp, OIDN): box 1.36, Gaussian 1.5 1.42, Blackman-Harris 1.5 1.44
(against the box-filtered reference, so partly a filter mismatch; at 4 spp without OIDN
Gaussian/B-H blur to 1.34/1.47 against box 1.06): box stays. Render time is about
1.3 s + 1.9 s / step rate per sample at 400 px plus a small scene sync, and about 4x that at
800 px (rate 2, 1 spp: 8.3-8.4 s; rate 1: 11.6 s). 2 samples hardly
beat 1 (measured, not investigated); 4 cut the error by 30-40 % at 4x the cost. OIDN
(``_cycles.with_openimagedenoise``) costs only 0.2-0.5 s here and gives the best error per
second at 1 spp.

``final`` (rate 2, 1 spp, OIDN) is the cheapest setting with an error at the level of rate 1
and 1 spp (1.50 vs 1.36-1.75) and renders the seed scene at 800 px in 8.9-9.8 s (rate 1,
1 spp, OIDN: 12.6-12.9 s; rate 1 without OIDN 11.6 s; measured side by side, two runs each),
which keeps the whole ``label-volumes render`` command, conversion included, under 20 s
(``benchmarks/render.py``: 12.9-13.2 s with an empty cache, 10.0-10.3 s warm).
Its 800 px render box-averaged to 400 px scores 0.95 (1.98) against the 400 px reference
(rate 1, 1 spp, OIDN: 0.86; rate 1 without OIDN: 1.08; rate 2 without OIDN: 1.26). For
higher quality pass ``--samples 4`` (4x the time, error -30 %). ``draft`` (rate 4, 1 spp, no
denoising) is for previews: 2.1 s at 400 px against 2.6 s, at about twice the error; the
per-sample cost has a floor (about 1.3 s at 400 px), so no setting is much faster. Side by
side at 400 px, rate 1 and 2 at 1 spp with OIDN and the reference are hard to tell apart.

Earlier measurements on five overlapping soft spheres (256 px, against an unbiased 1024-sample
render) agree: OIDN at 4 spp beat 64 spp without it; on a hard 3 mm sphere the box filter of
width 1 spreads an edge over fewer pixels than Gaussian 1.5 or Blackman-Harris 1.5 (Cycles'
default), integrates exactly over each pixel's area and keeps flat regions exact.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..convert.colors import srgb_to_linear
from ..convert.errors import LabelVolumesError

__all__ = [
    "PRESETS",
    "RenderError",
    "RenderPreset",
    "configure_render",
    "denoising_available",
    "render_still",
    "set_world_color",
]


class RenderError(LabelVolumesError, RuntimeError):
    """A render could not be written."""


@dataclass(frozen=True)
class RenderPreset:
    """One row of :data:`PRESETS`: everything ``configure_render`` sets that a preset decides."""

    samples: int
    volume_step_rate: float
    volume_max_steps: int
    use_denoising: bool
    pixel_filter_type: str
    filter_width: float
    use_adaptive_sampling: bool
    adaptive_threshold: float
    #: Samples for ``lit`` shading, always denoised: scattering is noisy where emission is not
    #: (the sample cut open, 256 px: 1 spp is speckled, 8 spp denoised is clean, 7.6 s).
    lit_samples: int = 8


#: The preset table, in one place. Values chosen from the measurements in the module docstring.
PRESETS: dict[str, RenderPreset] = {
    "draft": RenderPreset(
        samples=1,
        volume_step_rate=4.0,
        volume_max_steps=1024,
        use_denoising=False,
        pixel_filter_type="BOX",
        filter_width=1.0,
        use_adaptive_sampling=False,
        adaptive_threshold=0.0,
        lit_samples=2,
    ),
    "final": RenderPreset(
        samples=1,
        volume_step_rate=2.0,
        volume_max_steps=1024,
        use_denoising=True,
        pixel_filter_type="BOX",
        filter_width=1.0,
        use_adaptive_sampling=False,
        adaptive_threshold=0.0,
        lit_samples=8,
    ),
}

#: Bounces for emission-absorption (no scattering: nothing to bounce) and for lit volumes.
#: Measured on five overlapping volume objects (draft, 256 px): transparent_max_bounces 0, 2, 8
#: or 1024 and max_bounces 0 or 12 give identical images: volume objects are marched as one
#: volume stack and crossing their bounds costs no bounce. Transparent bounces only matter for
#: transparent surfaces (e.g. a future clipping-plane helper mesh), so Cycles' default 8 stays.
BOUNCES: dict[bool, dict[str, int]] = {
    False: {
        "max_bounces": 0,
        "diffuse_bounces": 0,
        "glossy_bounces": 0,
        "transmission_bounces": 0,
        "volume_bounces": 0,
        "transparent_max_bounces": 8,
    },
    True: {
        "max_bounces": 8,
        "diffuse_bounces": 2,
        "glossy_bounces": 2,
        "transmission_bounces": 4,
        "volume_bounces": 2,
        "transparent_max_bounces": 8,
    },
}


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


def configure_render(
    scene: Any,
    *,
    preset: str = "draft",
    size: tuple[int, int] = (800, 800),
    samples: int | None = None,
    background: tuple[float, float, float] | None = (1.0, 1.0, 1.0),
    transparent: bool = False,
    threads: int | None = None,
    lit: bool = False,
    denoise: bool | None = None,
    compositing: str = "linear",
) -> RenderPreset:
    """Set ``scene`` up for Cycles CPU renders of label volumes; returns the preset applied.

    * ``preset``: a key of :data:`PRESETS` (``"draft"`` or ``"final"``); ``samples`` and
      ``denoise`` override its sample count and denoising.
    * ``size``: output (width, height) in pixels, at 100 %.
    * ``background``: display colour (sRGB 0..1, like VTK's ``SetBackground``) of the world, or
      None to leave the world alone.
    * ``transparent``: transparent film (alpha 0 where only the world is seen; RGBA PNG).
    * ``threads``: a fixed thread count, or None for automatic.
    * ``lit``: False for emission-absorption (no bounces at all), True for lit, scattering
      volumes (a few volume and surface bounces).

    Colour management is made neutral (view transform Standard, look None, exposure 0, gamma 1)
    so label colours come out as written; volumes are ray-marched (biased, step rate from the
    preset); output is an 8-bit PNG. Raises ValueError on an unknown preset or bad size.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown render preset {preset!r}; expected one of {sorted(PRESETS)}")
    p = PRESETS[preset]
    if lit:
        p = replace(p, samples=p.lit_samples, use_denoising=True)
    if samples is not None:
        if int(samples) < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        p = replace(p, samples=int(samples))
    if denoise is not None:
        p = replace(p, use_denoising=bool(denoise))
    if p.use_denoising and not denoising_available():
        p = replace(p, use_denoising=False)
    width, height = (int(v) for v in size)
    if width < 1 or height < 1:
        raise ValueError(f"render size must be positive, got {size!r}")

    render = scene.render
    render.engine = "CYCLES"
    render.resolution_x = width
    render.resolution_y = height
    render.resolution_percentage = 100
    render.pixel_aspect_x = 1.0
    render.pixel_aspect_y = 1.0
    render.film_transparent = bool(transparent)
    render.use_border = False
    if threads is None:
        render.threads_mode = "AUTO"
    else:
        render.threads_mode = "FIXED"
        render.threads = max(1, int(threads))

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
    for key, value in BOUNCES[bool(lit)].items():
        setattr(cy, key, value)
    cy.pixel_filter_type = p.pixel_filter_type
    cy.filter_width = p.filter_width
    cy.seed = 0
    cy.use_animated_seed = False

    view = scene.view_settings
    if compositing not in ("linear", "display"):
        raise ValueError(f"compositing must be 'linear' or 'display', got {compositing!r}")
    # display: the shader already blends sRGB numbers (materials.set_compositing); write them
    # without applying the sRGB curve a second time
    view.view_transform = "Raw" if compositing == "display" else "Standard"
    view.look = "None"
    view.exposure = 0.0
    view.gamma = 1.0
    view.use_curve_mapping = False
    scene.display_settings.display_device = "sRGB"
    scene.sequencer_colorspace_settings.name = "sRGB"

    img = render.image_settings
    img.file_format = "PNG"
    img.color_mode = "RGBA" if transparent else "RGB"
    img.color_depth = "8"
    img.compression = 15
    with contextlib.suppress(AttributeError, TypeError):
        img.color_management = "FOLLOW_SCENE"

    if background is not None:
        set_world_color(scene, background, display_values=compositing == "display")
    return p


#: Pixels rendered beyond each edge of a denoised image and cut off afterwards:
#: OpenImageDenoise corrupts the 2-3 pixels at each image corner (measured: up to 26/255 on a
#: flat background, at every size from 64 to 256 px, whatever its quality or prefilter).
OVERSCAN_PX = 4


def render_still(scene: Any, path: str | os.PathLike[str], *, overscan: int | None = None) -> Path:
    """Render ``scene``'s current frame to ``path`` (format from the scene) and return the path.

    The render goes to a temporary file in the destination folder, renamed into place once it
    is complete, so a failed render never leaves a half-written or stale-looking file; an
    existing file at ``path`` is replaced only on success. Raises :class:`RenderError` when the
    folder does not exist or is not writable, when the scene has no camera, or when Blender
    writes nothing. This is the one function in the add-on's library code that uses bpy.ops.

    ``overscan`` pixels (default :data:`OVERSCAN_PX` when denoising, else 0) are rendered
    around the image with the same camera geometry and cut off before the file is placed.
    """
    if overscan is None:
        overscan = OVERSCAN_PX if scene.cycles.use_denoising else 0
    dest = Path(path).expanduser().resolve()
    folder = dest.parent
    if not folder.is_dir():
        raise RenderError(f"cannot render to {dest}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RenderError(f"cannot render to {dest}: folder {folder} is not writable")
    if scene.camera is None:
        raise RenderError("cannot render: the scene has no camera (scene.camera is None)")
    ext = dest.suffix or ".png"
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{dest.stem}.", suffix=f".partial{ext}", dir=folder
        )
    except OSError as exc:
        raise RenderError(f"cannot render to {dest}: {exc}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    render = scene.render
    old = (render.filepath, render.use_file_extension)
    try:
        tmp.unlink()  # Blender must create the file itself: its existence then means success
        render.filepath = str(tmp)
        render.use_file_extension = False
        with _overscanned(scene, overscan):
            result = _render_operator(scene)
        if "FINISHED" not in result or not tmp.is_file() or tmp.stat().st_size == 0:
            raise RenderError(f"Blender wrote no image for {dest} (render returned {result})")
        if overscan:
            _crop_png(tmp, overscan)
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


def _crop_png(path: Path, margin: int) -> None:
    """Cut ``margin`` pixels off every side of a PNG, bit for bit."""
    from .png import read_png, write_png

    try:
        image = read_png(path)
    except OSError as exc:
        raise RenderError(f"cannot read back the rendered image: {exc}") from exc
    write_png(path, image[margin:-margin, margin:-margin])


def _render_operator(scene: Any) -> set[str]:
    """Blender's render operator, writing the still to ``scene.render.filepath``."""
    import bpy

    return bpy.ops.render.render(write_still=True, scene=scene.name)

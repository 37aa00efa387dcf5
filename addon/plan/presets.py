"""The render presets, in one table: the Cycles settings a preset decides, and why.

The UI's preset list (names, tooltips), the command line's ``--preset`` choices and the
default preset all derive from :data:`PRESETS` and :data:`DEFAULT_PRESET`. Plain data: no bpy.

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

from dataclasses import dataclass

__all__ = [
    "BOUNCES",
    "DEFAULT_BACKGROUND",
    "DEFAULT_PRESET",
    "DEFAULT_SIZE",
    "PRESETS",
    "PRESET_NAMES",
    "RenderPreset",
    "describe_preset",
    "preset_items",
]


@dataclass(frozen=True)
class RenderPreset:
    """One row of :data:`PRESETS`: everything ``configure_render`` sets that a preset decides."""

    samples: int
    volume_step_rate: float
    use_denoising: bool
    #: Settings both presets share: Cycles' step cap, a 1-pixel box filter (crisp label
    #: edges) and no adaptive sampling (1 spp leaves nothing to adapt).
    volume_max_steps: int = 1024
    pixel_filter_type: str = "BOX"
    filter_width: float = 1.0
    use_adaptive_sampling: bool = False
    adaptive_threshold: float = 0.0
    #: Samples for ``lit-traced`` shading, always denoised: scattering is noisy where emission
    #: is not (the sample cut open, 256 px: 1 spp is speckled, 8 spp denoised is clean, 7.6 s).
    lit_samples: int = 8
    #: What the preset is for, the end of its tooltip.
    purpose: str = ""


#: The preset table, in one place. Values chosen from the measurements in the module docstring.
PRESETS: dict[str, RenderPreset] = {
    "draft": RenderPreset(
        samples=1,
        volume_step_rate=4.0,
        use_denoising=False,
        lit_samples=2,
        purpose="quick previews",
    ),
    "final": RenderPreset(
        samples=1,
        volume_step_rate=2.0,
        use_denoising=True,
        lit_samples=8,
        purpose="finished pictures",
    ),
}

#: The preset of the command line, the panel and ``configure_render`` alike.
DEFAULT_PRESET = "final"

#: The render size (pixels) and background (display sRGB 0..1) of the command line, the TOML
#: reader, the panel and ``configure_render`` alike.
DEFAULT_SIZE: tuple[int, int] = (800, 800)
DEFAULT_BACKGROUND: tuple[float, float, float] = (1.0, 1.0, 1.0)

#: The preset names, in table order (the command line's ``--preset`` choices).
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)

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


def _samples(n: int) -> str:
    return f"{n} sample" if n == 1 else f"{n} samples"


def describe_preset(name: str) -> str:
    """One line saying what preset ``name`` sets, from its row of :data:`PRESETS`."""
    p = PRESETS[name]
    text = (
        f"{_samples(p.samples)}, ray-march step rate {p.volume_step_rate:g}, "
        f"{'denoised' if p.use_denoising else 'no denoising'}; "
        f"lit-traced shading: {_samples(p.lit_samples)}, denoised"
    )
    return f"{text}: {p.purpose}" if p.purpose else text


def preset_items() -> list[tuple[str, str, str]]:
    """``(name, label, tooltip)`` of every preset, for a Blender EnumProperty."""
    return [(name, name.capitalize(), describe_preset(name)) for name in PRESETS]

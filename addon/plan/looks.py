"""What a structure's look can be, as plain data: shading and compositing modes, the default
colour, opacity and unit distance, what a structure shows (volume, surface, both) and its
surface's opacity, with their checks. The scene's materials (:mod:`..scene.volume_material`,
:mod:`..scene.surfaces`) and the jobs (:mod:`.jobs`) share these.
"""

from __future__ import annotations

from ...convert.errors import ArgumentError

__all__ = [
    "COMPOSITING_MODES",
    "DEFAULT_ALPHA",
    "DEFAULT_COLOR_SRGB",
    "DEFAULT_DISPLAY",
    "DEFAULT_SURFACE_ALPHA",
    "DEFAULT_UNIT_DISTANCE_MM",
    "DISPLAY_MODES",
    "SHADING_MODES",
    "check_display",
    "check_surface_alpha",
    "parse_display_item",
]

#: emission: VTK's look; lit: lit by the scene's lights with shadows, as emission-absorption
#: from a precomputed light grid (the cost of emission); lit-traced: the same path-traced.
SHADING_MODES = ("emission", "lit", "lit-traced")
COMPOSITING_MODES = ("linear", "display")

DEFAULT_COLOR_SRGB = (1.0, 1.0, 1.0)
DEFAULT_ALPHA = 0.25  # the seed's scalar opacity, per unit distance
#: VTK's default unit distance: only the fallback for a structure object that records none.
#: A job or load without a unit distance takes the atlas's own, one voxel's edge
#: (``Manifest.unit_distance_mm``, see :func:`...convert.manifest.unit_distance_of`).
DEFAULT_UNIT_DISTANCE_MM = 1.0

DISPLAY_MODES = ("volume", "surface", "both")
DEFAULT_DISPLAY = "volume"
DEFAULT_SURFACE_ALPHA = 1.0


def check_display(mode: str) -> str:
    """``mode`` if it is a display mode, else ValueError."""
    if mode not in DISPLAY_MODES:
        raise ValueError(f"display must be one of {', '.join(DISPLAY_MODES)}, got {mode!r}")
    return mode


def check_surface_alpha(alpha: float) -> float:
    """``alpha`` as a float if it is in 0..1, else ValueError."""
    a = float(alpha)
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"surface opacity must be in 0..1, got {alpha!r}")
    return a


def parse_display_item(item: str, where: str) -> tuple[str, float | None]:
    """A SPEC item ``volume``, ``surface``, ``both`` or ``surface:A``/``both:A`` (with the
    surface's opacity A) as (mode, alpha or None); ArgumentError where it is none of them."""
    mode, _, text = item.partition(":")
    if mode not in DISPLAY_MODES:
        raise ArgumentError(f"{where}: {item!r} is not volume, surface[:A] or both[:A]")
    if not text:
        return mode, None
    try:
        alpha = float(text)
    except ValueError:
        raise ArgumentError(f"{where}: {text!r} is not a surface opacity") from None
    if mode == "volume" or not 0.0 <= alpha <= 1.0:
        raise ArgumentError(
            f"{where}: {item!r}: a surface opacity in 0..1 goes with surface or both"
        )
    return mode, alpha

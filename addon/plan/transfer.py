"""Opacity <-> extinction conversion for the transfer function (pure Python, no bpy).

VTK's scalar opacity is "what fraction of light one *unit distance* of material absorbs":
an opacity alpha per unit distance d means a transmittance of (1 - alpha) over d, so the
extinction coefficient is sigma = -ln(1 - alpha) / d and a slab of length L transmits
exp(-sigma L) = (1 - alpha) ** (L / d).
"""

from __future__ import annotations

import math

# alpha = 1 would be an infinite extinction. It is capped at 1 - ALPHA_EPSILON, i.e.
# sigma = -ln(1e-6) / d ~ 13.8 / d: light is attenuated to 1e-6 over one unit distance, to
# 1/e within d / 13.8 and to below 1/255 within about 0.4 d (for d = 1 mm: "opaque within a
# fraction of a 1 mm voxel") while staying finite for the ray marcher.
ALPHA_EPSILON = 1e-6
MAX_ALPHA = 1.0 - ALPHA_EPSILON


def extinction_per_mm(alpha: float, unit_distance_mm: float) -> float:
    """The extinction coefficient (per mm) for an opacity ``alpha`` per ``unit_distance_mm``.

    ``alpha`` must lie in [0, 1]; alpha = 1 is capped at 1 - 1e-6 (about 13.8 / d, opaque
    within a small fraction of the unit distance). Raises ValueError for alpha outside
    [0, 1] (or NaN) and for a unit distance that is not strictly positive.
    """
    alpha = float(alpha)
    d = float(unit_distance_mm)
    if not 0.0 <= alpha <= 1.0:  # also rejects NaN
        raise ValueError(f"opacity must be in [0, 1], got {alpha}")
    if not d > 0.0 or math.isinf(d):
        raise ValueError(f"unit distance must be a positive number of mm, got {d}")
    return -math.log1p(-min(alpha, MAX_ALPHA)) / d


def opacity_per_unit(extinction: float, unit_distance_mm: float) -> float:
    """The inverse: opacity over ``unit_distance_mm`` for an extinction per mm."""
    if extinction < 0.0:
        raise ValueError(f"extinction must be >= 0, got {extinction}")
    if not unit_distance_mm > 0.0:
        raise ValueError(f"unit distance must be > 0, got {unit_distance_mm}")
    return -math.expm1(-extinction * unit_distance_mm)

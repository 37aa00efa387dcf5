"""A structure's look, set through its object's custom properties (no rebuild): colour,
opacity per unit distance, visibility, clipping, and what it shows (volume, surface, both).
The atlas's materials read these properties (:mod:`.volume_material`, :mod:`.surface_material`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

from ...convert.colors import srgb_to_linear
from ..plan.looks import (
    DEFAULT_ALPHA,
    DEFAULT_COLOR_SRGB,
    DEFAULT_UNIT_DISTANCE_MM,
    check_display,
    check_surface_alpha,
)
from ..plan.transfer import extinction_per_mm
from . import surfaces
from .volume_material import (
    ALPHA_PROP,
    CLIPPED_PROP,
    COLOR_PROP,
    COLOR_SRGB_PROP,
    EXTINCTION_PROP,
    UNIT_DISTANCE_PROP,
)

__all__ = ["set_structure_look"]


def set_structure_look(
    obj: Any,
    *,
    color_srgb: Sequence[float] | None = None,
    alpha: float | None = None,
    unit_distance_mm: float | None = None,
    visible: bool | None = None,
    clipped: bool | None = None,
    display: str | None = None,
    surface_alpha: float | None = None,
) -> None:
    """Set a structure's transfer function through its custom properties (no rebuild).

    ``color_srgb`` is 0..1 sRGB (as in colour tables) and stored scene-linear in ``lv_color``;
    ``alpha`` is the opacity per ``unit_distance_mm`` (VTK's scalar opacity), stored as
    ``lv_extinction`` = -ln(1 - alpha) / d. Arguments left None keep their current value;
    properties missing on ``obj`` get defaults (white, alpha 0.25 per 1 mm, clipped).
    ``visible`` drives hide_render and hide_viewport (of the volume, the surface or both:
    ``display`` is volume, surface or both, ``surface_alpha`` the surface's opacity 0..1; see
    :mod:`.surfaces`, whose surface objects follow every change).
    """
    if display is not None:
        check_display(display)
    if surface_alpha is not None:
        check_surface_alpha(surface_alpha)
    was_visible = surfaces.structure_visible(obj)

    if color_srgb is not None:
        rgb = tuple(float(c) for c in color_srgb)
        if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
            raise ValueError(f"color_srgb must be 3 values in 0..1, got {color_srgb}")
    else:
        rgb = tuple(obj.get(COLOR_SRGB_PROP, DEFAULT_COLOR_SRGB))
    a = float(alpha) if alpha is not None else float(obj.get(ALPHA_PROP, DEFAULT_ALPHA))
    d = (
        float(unit_distance_mm)
        if unit_distance_mm is not None
        else float(obj.get(UNIT_DISTANCE_PROP, DEFAULT_UNIT_DISTANCE_MM))
    )
    sigma = extinction_per_mm(a, d)  # validates alpha and d before anything is written

    obj[COLOR_SRGB_PROP] = list(rgb)
    obj[COLOR_PROP] = [float(c) for c in srgb_to_linear(rgb)]
    obj[ALPHA_PROP] = a
    obj[UNIT_DISTANCE_PROP] = d
    obj[EXTINCTION_PROP] = sigma
    if clipped is not None:
        obj[CLIPPED_PROP] = 1.0 if clipped else 0.0
    elif CLIPPED_PROP not in obj:
        obj[CLIPPED_PROP] = 1.0
    _describe_properties(obj)
    if display is not None or surface_alpha is not None:
        surfaces.set_surface_look(obj, display=display, surface_alpha=surface_alpha)
    if visible is not None or display is not None:
        surfaces.show(obj, was_visible if visible is None else visible)
    surfaces.follow(obj)
    obj.update_tag()


def _describe_properties(obj: Any) -> None:
    """UI hints for the custom properties (colour pickers, ranges), best effort."""
    hints = {
        COLOR_SRGB_PROP: {"subtype": "COLOR_GAMMA", "min": 0.0, "max": 1.0},
        COLOR_PROP: {"subtype": "COLOR", "min": 0.0},
        ALPHA_PROP: {"min": 0.0, "max": 1.0},
        UNIT_DISTANCE_PROP: {"min": 1e-6},
        EXTINCTION_PROP: {"min": 0.0},
        CLIPPED_PROP: {"min": 0.0, "max": 1.0},
    }
    for key, hint in hints.items():
        with contextlib.suppress(TypeError, KeyError, AttributeError):
            obj.id_properties_ui(key).update(**hint)

"""The scale bar: a bar of a round length in millimetres and its label, in a corner.

Its length in pixels is VTK's camera model at the focal point's depth
(:meth:`..plan.vtk_camera.VtkCamera.mm_per_pixel`): exact everywhere for an orthographic
camera; with perspective, true for what lies at the focal point's depth (nearer things look
larger, farther ones smaller).
"""

from __future__ import annotations

import math

from ..plan.vtk_camera import VtkCamera
from .shapes import RGB8, Measure, Rect, Shape, Text, in_corner, layout_sizes

__all__ = ["auto_length_mm", "bar_label", "scale_bar_shapes"]

#: The fraction of the image's width an automatic bar is closest to.
AUTO_FRACTION = 0.2


def auto_length_mm(mm_per_px: float, width: int) -> float:
    """A round length (1, 2 or 5 x 10^k mm) nearest a fifth of the image's width."""
    target = AUTO_FRACTION * width * mm_per_px
    k = math.floor(math.log10(target))
    choices = [m * 10.0**e for e in (k - 1, k, k + 1) for m in (1, 2, 5)]
    return min(choices, key=lambda c: (abs(math.log(c / target)), c))


def bar_label(mm: float) -> str:
    """``5 mm``, ``0.5 mm`` or, below a millimetre, ``20 µm`` (no trailing zeros)."""
    if mm < 1.0:
        return f"{mm * 1000.0:.4g} µm"
    return f"{mm:.4g} mm"


def scale_bar_shapes(
    cam: VtkCamera,
    size: tuple[int, int],
    length_mm: float | None,
    corner: str,
    color: RGB8,
    measure: Measure,
) -> list[Shape]:
    """The bar (``length_mm``; None: :func:`auto_length_mm`) and its label above it, centred,
    in ``corner`` of an image of ``size`` (w, h) seen through ``cam``."""
    width, height = size
    mm_px = cam.mm_per_pixel(height)
    mm = auto_length_mm(mm_px, width) if length_mm is None else float(length_mm)
    length = mm / mm_px
    s = layout_sizes(width, height)
    label = bar_label(mm)
    text_w, _text_h = measure(label, s.font)
    thick = max(2.0, round(1.5 * s.line))
    gap = max(2.0, s.font * 0.35)
    box_w, box_h = max(length, text_w), thick + gap + s.font
    x, y = in_corner(corner, (box_w, box_h), size, s.margin)
    bar_x = x + (box_w - length) / 2.0
    centre = bar_x + length / 2.0
    return [
        Rect(bar_x, y + box_h - thick, length, thick, color),
        Text(centre, y + box_h - thick - gap, label, s.font, color, anchor="middle"),
    ]

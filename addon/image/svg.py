"""The overlays as an SVG beside the image: the render embedded (as the PNG written before
the overlays were burnt in), each bar, line, swatch and text an element of its own, so that
colours and words stay editable in Inkscape or Illustrator."""

from __future__ import annotations

import base64
from collections.abc import Sequence
from xml.sax.saxutils import escape, quoteattr

from .shapes import Line, Rect, Shape

__all__ = ["FONT_FAMILY", "svg_document"]

#: Blender's interface font (what the raster draws with), then common fallbacks.
FONT_FAMILY = "Inter, 'DejaVu Sans', Helvetica, Arial, sans-serif"


def _rgb(color: Sequence[int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*color)


def _element(s: Shape) -> str:
    if isinstance(s, Rect):
        return (f'<rect x="{s.x:.3f}" y="{s.y:.3f}" width="{s.w:.3f}" height="{s.h:.3f}" '
                f'fill="{_rgb(s.color)}"/>')  # fmt: skip
    if isinstance(s, Line):
        return (f'<line x1="{s.x0:.3f}" y1="{s.y0:.3f}" x2="{s.x1:.3f}" y2="{s.y1:.3f}" '
                f'stroke="{_rgb(s.color)}" stroke-width="{s.width:.3f}"/>')  # fmt: skip
    anchor = {"left": "start", "middle": "middle", "right": "end"}[s.anchor]
    return (f'<text x="{s.x:.3f}" y="{s.y:.3f}" font-size="{s.size}" text-anchor="{anchor}" '
            f'font-family={quoteattr(FONT_FAMILY)} fill="{_rgb(s.color)}">{escape(s.text)}'
            "</text>")  # fmt: skip


def svg_document(
    png: bytes,
    size: tuple[int, int],
    shapes: Sequence[Shape],
    widen: int = 0,
    fill: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
) -> str:
    """An SVG of ``size`` (w, h) pixels: the PNG ``png`` as its picture, then ``shapes``;
    ``widen`` pixels right of it (a legend beside the picture) on a ``fill`` background."""
    w, h = size
    picture = base64.b64encode(png).decode("ascii")
    total = w + widen
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{total}" height="{h}" '
        f'viewBox="0 0 {total} {h}">',
    ]
    if widen and fill[3] > 0:
        rgb = tuple(round(c * 255) for c in fill[:3])
        lines.append(f'<rect id="strip" x="{w}" y="0" width="{widen}" height="{h}" '
                     f'fill="{_rgb(rgb)}"/>')  # fmt: skip
    lines += [
        f'<image id="render" x="0" y="0" width="{w}" height="{h}" '
        f'href="data:image/png;base64,{picture}"/>',
        '<g id="overlays">',
        *(f"  {_element(s)}" for s in shapes),
        "</g>",
        "</svg>",
    ]
    return "\n".join(lines) + "\n"

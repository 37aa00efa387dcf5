"""Structure labels: each selected structure's name beside the picture, a leader line to the
projected centre of its visible part, the labels stacked in a column on the nearer side so
that none overlaps another."""

from __future__ import annotations

from collections.abc import Sequence

from .shapes import RGB8, Line, Measure, Shape, Text, layout_sizes

__all__ = ["annotation_shapes"]


def _stack(ys: list[float], row: float, top: float, bottom: float) -> list[float]:
    """Label positions as near ``ys`` (sorted) as they can be, ``row`` apart, in
    [top, bottom]: pushed down past each other, then the column moved up to fit."""
    out: list[float] = []
    for y in ys:
        out.append(max(y, top, out[-1] + row if out else top))
    overflow = (out[-1] - bottom) if out else 0.0
    if overflow > 0:
        out = [y - overflow for y in out]
        for n in range(len(out) - 2, -1, -1):  # keep them apart after the move
            out[n] = min(out[n], out[n + 1] - row)
    return out


def annotation_shapes(
    anchors: Sequence[tuple[str, float, float]],
    size: tuple[int, int],
    color: RGB8,
    measure: Measure,
) -> list[Shape]:
    """Labels for ``anchors`` (name, x, y in pixels): those left of the middle in a column at
    the left edge, the others at the right edge, each with a leader line to its anchor."""
    width, height = size
    s = layout_sizes(width, height)
    row = s.font * 1.35
    shapes: list[Shape] = []
    for left in (True, False):
        side = sorted((a for a in anchors if (a[1] < width / 2) == left), key=lambda a: a[2])
        if not side:
            continue
        ys = _stack([a[2] for a in side], row, s.margin + s.font, height - s.margin)
        for (name, x, y), at in zip(side, ys, strict=True):
            text_w, _ = measure(name, s.font)
            if left:
                tx, end = s.margin, s.margin + text_w + s.font * 0.3
                shapes.append(Text(tx, at + 0.35 * s.font, name, s.font, color))
            else:
                tx, end = width - s.margin, width - s.margin - text_w - s.font * 0.3
                shapes.append(Text(tx, at + 0.35 * s.font, name, s.font, color, anchor="right"))
            shapes.append(Line(end, at, x, y, max(1.0, s.line * 0.7), color))
            shapes.append(Line(x - 1.5, y, x + 1.5, y, 3.0, color))  # a dot at the anchor
    return shapes

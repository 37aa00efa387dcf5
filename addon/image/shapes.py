"""The shapes overlays are made of, in pixel coordinates (x to the right, y down from the top
left corner; pixel (i, j) covers [i, i+1) x [j, j+1)), and the choices every overlay shares:
corners, sizes relative to the image, and a colour that stands out on the background."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = [
    "RGB8",
    "Line",
    "Measure",
    "Rect",
    "Shape",
    "Text",
    "contrast_color",
    "hex_color",
    "in_corner",
    "layout_sizes",
]

#: An 8-bit sRGB colour, as written into the image (no colour management).
RGB8 = tuple[int, int, int]
#: The width and height in pixels of a text at a font size (px): the raster's own metrics.
Measure = Callable[[str, int], tuple[float, float]]


@dataclass(frozen=True)
class Rect:
    """A filled rectangle; its edges may fall between pixels (covered in part)."""

    x: float
    y: float
    w: float
    h: float
    color: RGB8


@dataclass(frozen=True)
class Line:
    """A straight line of ``width`` pixels from (x0, y0) to (x1, y1), with square ends."""

    x0: float
    y0: float
    x1: float
    y1: float
    width: float
    color: RGB8


@dataclass(frozen=True)
class Text:
    """A line of text whose baseline starts at (x, y) (``anchor`` left), is centred on x
    (middle) or ends at x (right); ``size`` is the font size in pixels."""

    x: float
    y: float
    text: str
    size: int
    color: RGB8
    anchor: str = "left"


Shape = Rect | Line | Text


@dataclass(frozen=True)
class Sizes:
    """Sizes of an image's overlays in pixels: text, margin from the edges, line width."""

    font: int
    margin: int
    line: float


def layout_sizes(width: int, height: int) -> Sizes:
    """Overlay sizes that read well at any image size: text about 1/36 of the shorter side
    (at least 9 px), a margin of about 1/30, lines about 1/200 (at least 1.5 px)."""
    short = min(width, height)
    return Sizes(max(9, round(short / 36)), max(3, round(short / 30)), max(1.5, short / 200))


def contrast_color(background: Sequence[float] | None) -> RGB8:
    """Black on a light background, white on a dark one (the background as display sRGB
    0..1; None, a transparent film: black, for a figure on a white page)."""
    if background is None:
        return (0, 0, 0)
    r, g, b = (float(c) for c in background)
    luma = 0.2126 * r + 0.7152 * g + 0.0722 * b  # of the display values: good enough here
    return (0, 0, 0) if luma >= 0.5 else (255, 255, 255)


def hex_color(color: Sequence[float]) -> RGB8:
    """A display colour 0..1 as the 8-bit sRGB numbers a table wrote (exact round trip of
    ``int / 255``)."""
    return tuple(max(0, min(255, round(float(c) * 255.0))) for c in color[:3])  # type: ignore[return-value]


def in_corner(
    corner: str, box: tuple[float, float], image: tuple[int, int], margin: float
) -> tuple[float, float]:
    """The top left corner of a ``box`` (w, h) placed in ``corner`` of ``image`` (w, h),
    ``margin`` pixels from its edges."""
    (w, h), (width, height) = box, image
    x = width - margin - w if corner.endswith("right") else margin
    y = height - margin - h if corner.startswith("bottom") else margin
    return float(x), float(y)

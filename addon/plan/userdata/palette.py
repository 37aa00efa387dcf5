"""Colours of the data drawn in the atlas: a stable palette of exact 8-bit sRGB colours, the
``#rrggbb`` texts that name them, and the legend entries that list them.

Groups of points and neurons take their colours from one sequence, in the order they first
appear: the point groups first, then the neurons, so that no two share a colour. The sequence
is :func:`...convert.colors.distinct_colors` (the one that colours labels a table leaves out)
rounded to 8 bits: the same inputs give the same colours, and adding a group keeps the colours
of those before it.
"""

from __future__ import annotations

from dataclasses import dataclass

from ....convert.colors import distinct_colors

__all__ = ["RGB8", "LegendEntry", "hex_color", "palette8", "parse_hex_color", "unit"]

#: An exact 8-bit sRGB colour (0..255 each).
RGB8 = tuple[int, int, int]


@dataclass(frozen=True)
class LegendEntry:
    """One line of a legend: what is drawn (``kind``: ``points``, ``neuron`` or
    ``compartment``), its name and its exact 8-bit sRGB colour."""

    name: str
    color: RGB8
    kind: str = "points"

    @property
    def hex(self) -> str:
        """The colour as ``#rrggbb``."""
        return hex_color(self.color)


def palette8(n: int) -> list[RGB8]:
    """The first ``n`` colours of the palette, 8-bit sRGB (a prefix of ``palette8(n + 1)``)."""
    return [tuple(round(255 * c) for c in rgb) for rgb in distinct_colors(n)]  # type: ignore[misc]


def parse_hex_color(text: str) -> RGB8 | None:
    """``#rrggbb`` as 8-bit sRGB, None where ``text`` is not one."""
    text = text.strip()
    if len(text) != 7 or text[0] != "#":
        return None
    try:
        return int(text[1:3], 16), int(text[3:5], 16), int(text[5:7], 16)
    except ValueError:
        return None


def hex_color(color: RGB8) -> str:
    """An 8-bit sRGB colour as ``#rrggbb``."""
    return "#{:02x}{:02x}{:02x}".format(*color)


def unit(color: RGB8) -> tuple[float, float, float]:
    """An 8-bit sRGB colour as display values 0..1."""
    return (color[0] / 255.0, color[1] / 255.0, color[2] / 255.0)

"""The legend: a swatch in each structure's exact table colour and its name, in columns.

Which structures: every visible one, or those a selector names (comma-separated selectors,
as ``--structure`` takes them); a selector naming a group of the hierarchy (``Isocortex``,
not a glob) lists the group by its name, in its own table colour, while any of its structures
shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ...convert.manifest import Manifest
from ...convert.tables.hierarchy import matching_labels, structures_selected
from ..plan.jobs import StructureSpec, split_selectors
from .shapes import RGB8, Measure, Rect, Shape, Text, hex_color, in_corner, layout_sizes

__all__ = ["BESIDE", "Entry", "beside_width", "legend_entries", "legend_shapes",
           "shown_structures"]  # fmt: skip


@dataclass(frozen=True)
class Entry:
    """One line of the legend: a name and its swatch's 8-bit sRGB colour."""

    name: str
    color: RGB8


def shown_structures(manifest: Manifest, specs: Sequence[StructureSpec]) -> dict[int, RGB8]:
    """The label and colour of every structure a job shows: all, as the table colours them,
    then each ``--structure`` spec in order (hidden ones go, recoloured ones change)."""
    colors = {s.label: hex_color(s.color) for s in manifest.structures}
    visible = dict.fromkeys(colors, True)
    for spec in specs:
        for label in structures_selected(manifest, spec.selector):
            if spec.visible is not None:
                visible[label] = spec.visible
            if spec.color is not None:
                colors[label] = hex_color(spec.color)
    return {label: c for label, c in colors.items() if visible[label]}


def legend_entries(manifest: Manifest, shown: dict[int, RGB8], selector: str = "*") -> list[Entry]:
    """The legend's lines, in the manifest's order: of the ``shown`` structures (label:
    colour, :func:`shown_structures`) those each selector picks (``*``: all), and a group
    named by a selector once, where any of its structures shows."""
    names = {s.label: s.name for s in manifest.structures}
    paths = {s.label: list(s.id_path or [s.label]) for s in manifest.structures}
    groups = {g.label: g for g in manifest.groups}
    entries: list[Entry] = []
    seen: set[int] = set()
    for part in split_selectors(selector):
        exact = not any(c in part for c in "*?[")  # a glob lists structures, not groups
        named = [v for v in sorted(matching_labels(manifest, part)) if v in groups and exact]
        for label in named:
            if label not in seen and any(v in shown for v in _below(manifest, label)):
                seen.add(label)
                entries.append(Entry(groups[label].name, hex_color(groups[label].color)))
        for label in structures_selected(manifest, part):
            if label not in shown or label in seen:
                continue
            if not any(v in named for v in paths[label]):
                seen.add(label)
                entries.append(Entry(names[label], shown[label]))
    return entries


def _below(manifest: Manifest, group: int) -> list[int]:
    return [s.label for s in manifest.structures if group in (s.id_path or ())]


def legend_shapes(
    entries: Sequence[Entry],
    size: tuple[int, int],
    corner: str,
    text_color: RGB8,
    measure: Measure,
) -> list[Shape]:
    """Swatches and names in ``corner``, in as many columns as the image's height needs; the
    text made smaller (down to :data:`MIN_FONT` px) where the columns would not fit across.
    ``beside``: in a strip right of the picture (:func:`beside_width` wide), at the top."""
    if not entries:
        return []
    width, height = size
    s = layout_sizes(width, height)
    for font in range(s.font, MIN_FONT - 1, -1):
        layout = _columns(entries, font, size, s.margin, measure)
        fits = layout[1][0] <= width - 2 * s.margin or corner == BESIDE
        if fits or font == MIN_FONT:
            break
    (columns, widths, row, swatch, gap), box = layout
    if corner == BESIDE:
        x0, y0 = float(width + s.margin), float(s.margin)
    else:
        x0, y0 = in_corner(corner, box, size, s.margin)
    shapes: list[Shape] = []
    for column, w in zip(columns, widths, strict=True):
        for n, entry in enumerate(column):
            top = y0 + n * row + (row - swatch) / 2.0
            shapes.append(Rect(round(x0), round(top), swatch, swatch, entry.color))
            baseline = top + swatch * 0.85
            shapes.append(Text(x0 + swatch + font * 0.5, baseline, entry.name, font, text_color))
        x0 += w + gap
    return shapes


#: The smallest legend text (px).
MIN_FONT = 6
#: The legend's place right of the picture, the image widened for it.
BESIDE = "beside"


def beside_width(entries: Sequence[Entry], size: tuple[int, int], measure: Measure) -> int:
    """How many pixels the image grows by to the right for a legend placed beside it."""
    if not entries:
        return 0
    s = layout_sizes(*size)
    box = _columns(entries, s.font, size, s.margin, measure)[1]
    return math.ceil(box[0] + 2 * s.margin)


def _columns(
    entries: Sequence[Entry], font: int, size: tuple[int, int], margin: int, measure: Measure
) -> tuple[tuple[list, list[float], int, int, float], tuple[float, float]]:
    """The legend laid out in columns at ``font`` px: (columns, their widths, row height,
    swatch size, gap between columns) and the whole box (w, h)."""
    row = round(font * 1.45)
    swatch = round(font * 0.95)
    rows = max(1, min(len(entries), (size[1] - 2 * margin) // row))
    columns = [list(entries[n : n + rows]) for n in range(0, len(entries), rows)]
    widths = [swatch + font * 0.5 + max(measure(e.name, font)[0] for e in c) for c in columns]
    gap = font * 1.2
    box = (sum(widths) + gap * (len(columns) - 1), rows * row)
    return (columns, widths, row, swatch, gap), box

"""The orientation triad: three arrows along the atlas's world axes as the camera sees them,
each tipped with the anatomical letter of the side it points to (R/L, A/P, S/I from the
atlas's space, RAS or LPS), or x, y, z where the space is unknown.

World axes, not file axes: a mirrored file and its right-handed twin convert to the same world
(the converter stores both right-handed), so the same view gets the same letters.
"""

from __future__ import annotations

import numpy as np

from ..plan.vtk_camera import VtkCamera, vtk_view_basis
from .shapes import RGB8, Line, Measure, Shape, Text, in_corner, layout_sizes

__all__ = ["AXIS_LETTERS", "axes_shapes", "axis_letters"]

#: The letter at the positive end of world x, y and z, per space.
AXIS_LETTERS: dict[str, tuple[str, str, str]] = {
    "RAS": ("R", "A", "S"),
    "LPS": ("L", "P", "S"),
    "unknown": ("x", "y", "z"),
}
#: Arrows shorter than this fraction of their length (an axis almost along the view) are
#: left out: their letter would sit on the origin.
MIN_SHOWN = 0.2


def axis_letters(space: str) -> tuple[str, str, str]:
    """The letters of world +x, +y, +z in ``space`` (case-insensitive; others: x, y, z)."""
    return AXIS_LETTERS.get(space.strip().upper(), AXIS_LETTERS["unknown"])


def axes_shapes(
    cam: VtkCamera,
    space: str,
    size: tuple[int, int],
    corner: str,
    color: RGB8,
    measure: Measure,
) -> list[Shape]:
    """Three arrows (lines from a common origin) and their letters in ``corner``."""
    width, height = size
    s = layout_sizes(width, height)
    arm = max(12.0, 2.6 * s.font)
    room = arm + s.font  # each side of the origin: the arm and its letter
    ox, oy = in_corner(corner, (2 * room, 2 * room), size, s.margin)
    ox, oy = ox + room, oy + room
    sideways, up, _ = vtk_view_basis(cam)
    shapes: list[Shape] = []
    for axis, letter in enumerate(axis_letters(space)):
        e = np.zeros(3)
        e[axis] = 1.0
        v = np.array([float(e @ sideways), -float(e @ up)])  # on screen, y down
        if np.linalg.norm(v) < MIN_SHOWN:
            continue
        tip = (ox + arm * v[0], oy + arm * v[1])
        shapes.append(Line(ox, oy, tip[0], tip[1], s.line, color))
        unit = v / np.linalg.norm(v)
        cx = tip[0] + unit[0] * (0.6 * s.font)
        cy = tip[1] + unit[1] * (0.6 * s.font)
        shapes.append(Text(cx, cy + 0.36 * s.font, letter, s.font, color, anchor="middle"))
    return shapes

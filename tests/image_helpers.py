"""Reading rendered PNGs back as numpy arrays (through VTK, independently of Blender)."""

from __future__ import annotations

from label_volumes.addon.png import read_png  # noqa: F401  (re-exported for the tests)


def srgb8(linear: float) -> float:
    """The 8-bit sRGB code of a linear value."""
    from label_volumes.convert.colors import linear_to_srgb

    return 255.0 * float(linear_to_srgb(linear))

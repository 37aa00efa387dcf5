"""A rendered image that shows nothing but the background, and the one line that says so.

A render of nothing is not an error (exit code 0: hiding everything can be meant), but it is
mostly a mistake whose cause the picture does not show: every structure hidden or clipped
away, a camera looking away from the atlas, or an opacity far too low for the data's scale
(0.25 per 1 mm through 32 um cells came out 253..255 on white).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ...convert.colors import linear_to_srgb

__all__ = ["BLANK_LEVELS", "blank_line", "shows_only_background"]

#: A pixel within this many 8-bit levels of the background (of alpha 0 on a transparent film)
#: counts as background: differences this small cannot be seen.
BLANK_LEVELS = 3


def shows_only_background(
    path: str | os.PathLike[str], background: Sequence[float], transparent: bool
) -> bool:
    """True where every pixel of the image file is the background: within
    :data:`BLANK_LEVELS` of the display colour ``background`` (sRGB 0..1), or, on a transparent
    film, of alpha 0. Reads any format Blender writes (float files are scene-linear)."""
    import bpy

    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = image.size
        pixels = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        is_float = image.is_float
    finally:
        bpy.data.images.remove(image)
    pixels = pixels.reshape(-1, 4).astype(np.float64)
    limit = BLANK_LEVELS / 255.0
    if transparent:
        return bool(np.all(pixels[:, 3] <= limit))
    rgb = pixels[:, :3]
    if is_float:
        rgb = linear_to_srgb(np.clip(rgb, 0.0, 1.0))
    return bool(np.all(np.abs(rgb - np.asarray(background, dtype=np.float64)) <= limit))


def blank_line(
    path: str | os.PathLike[str], opacity: float, unit_distance_mm: float, voxel_mm: float
) -> str:
    """The warning for a render of nothing but background, naming the likely causes and the
    numbers that show whether the opacity fits the data's scale."""
    return (
        f"warning: {path} shows nothing but the background: every structure hidden or clipped "
        "away, the camera looking away from the atlas, or the opacity too low for the data's "
        f"scale ({opacity:g} per {unit_distance_mm:.3g} mm here; its voxels are {voxel_mm:.3g} mm)"
    )

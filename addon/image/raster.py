"""Shapes burnt into an image: rectangles and lines by their exact pixel coverage, text
rasterised by Blender's font library (``blf``, drawing into an image buffer, no GPU needed).

A pixel fully inside a rectangle takes its colour exactly (the legend's swatches are the
table's numbers); edges and text blend by coverage, over the render's alpha where the film is
transparent.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .shapes import Line, Rect, Shape, Text

__all__ = ["burn", "composite", "measure_text", "text_mask"]

#: blf's font: Blender's own interface font (id 0), loaded with Blender.
FONT = 0


def measure_text(text: str, size: int) -> tuple[float, float]:
    """Width and height (px) of ``text`` at font ``size`` px."""
    import blf

    blf.size(FONT, size)
    w, h = blf.dimensions(FONT, text)
    return float(w), float(h)


@functools.lru_cache(maxsize=512)
def text_mask(text: str, size: int) -> tuple[np.ndarray, int, int]:
    """The coverage (0..1, row 0 at the top) of ``text`` drawn at ``size`` px, with the
    column of its start and the row of its baseline within the mask."""
    import blf
    import imbuf

    from .png import read_png

    w, _ = measure_text(text, size)
    pad = max(2, size // 4)
    width, height = math.ceil(w) + 2 * pad, math.ceil(size * 1.6) + 2 * pad
    descent = math.ceil(size * 0.35) + pad
    buffer = imbuf.new((width, height))
    fd, name = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    try:
        with blf.bind_imbuf(FONT, buffer):
            blf.size(FONT, size)
            blf.color(FONT, 1.0, 1.0, 1.0, 1.0)
            blf.position(FONT, pad, descent, 0)
            blf.draw_buffer(FONT, text)
        imbuf.write(buffer, filepath=name)
        pixels = read_png(name)
    finally:
        buffer.free()
        with contextlib.suppress(OSError):
            os.unlink(name)
    scale = 65535.0 if pixels.dtype == np.uint16 else 255.0
    mask = pixels[..., :3].max(axis=-1) / scale
    if pixels.shape[-1] == 4:
        mask = np.maximum(mask, pixels[..., 3] / scale) * (pixels[..., :3].max(axis=-1) > 0)
    return mask.astype(np.float32), pad, height - 1 - descent


def _axis_cover(lo: float, hi: float, n: int) -> tuple[int, np.ndarray]:
    """First index and coverage of pixels [i, i+1) by [lo, hi) along one axis of n pixels."""
    i0, i1 = max(0, math.floor(lo)), min(n, math.ceil(hi))
    if i1 <= i0:
        return 0, np.zeros(0)
    idx = np.arange(i0, i1, dtype=np.float64)
    return i0, np.clip(np.minimum(idx + 1, hi) - np.maximum(idx, lo), 0.0, 1.0)


def _blend(rgba: np.ndarray, y0: int, x0: int, cover: np.ndarray, color: Sequence[int]) -> None:
    """Paint ``color`` over ``rgba`` (float 0..1, H x W x 4) by ``cover`` from (y0, x0)."""
    h, w = cover.shape
    region = rgba[y0 : y0 + h, x0 : x0 + w]
    cover = cover[: region.shape[0], : region.shape[1], None]
    c = np.asarray(color, dtype=np.float64) / 255.0
    region[..., :3] = region[..., :3] * (1.0 - cover) + c * cover
    region[..., 3:] = region[..., 3:] + (1.0 - region[..., 3:]) * cover


def _line_cover(line: Line, shape: tuple[int, int]) -> tuple[int, int, np.ndarray]:
    """Coverage of a thick line, 4 x 4 samples a pixel, over its bounding box."""
    r = line.width / 2.0
    xs, ys = (line.x0, line.x1), (line.y0, line.y1)
    x0, x1 = max(0, math.floor(min(xs) - r)), min(shape[1], math.ceil(max(xs) + r))
    y0, y1 = max(0, math.floor(min(ys) - r)), min(shape[0], math.ceil(max(ys) + r))
    if x1 <= x0 or y1 <= y0:
        return 0, 0, np.zeros((0, 0))
    sub = (np.arange(4) + 0.5) / 4.0
    gx = (np.arange(x0, x1)[:, None] + sub).ravel()
    gy = (np.arange(y0, y1)[:, None] + sub).ravel()
    px, py = np.meshgrid(gx, gy)
    d = np.array([line.x1 - line.x0, line.y1 - line.y0])
    length = max(float(np.hypot(*d)), 1e-9)
    u = d / length
    t = (px - line.x0) * u[0] + (py - line.y0) * u[1]
    n = -(px - line.x0) * u[1] + (py - line.y0) * u[0]
    inside = (t >= 0) & (t <= length) & (np.abs(n) <= r)
    cover = inside.reshape(y1 - y0, 4, x1 - x0, 4).mean(axis=(1, 3))
    return y0, x0, cover


def composite(rgba: np.ndarray, shapes: Sequence[Shape]) -> None:
    """Draw ``shapes`` in order onto ``rgba`` (float 0..1, H x W x 4), in place."""
    height, width = rgba.shape[:2]
    for s in shapes:
        if isinstance(s, Rect):
            x0, cx = _axis_cover(s.x, s.x + s.w, width)
            y0, cy = _axis_cover(s.y, s.y + s.h, height)
            if cx.size and cy.size:
                _blend(rgba, y0, x0, np.outer(cy, cx), s.color)
        elif isinstance(s, Line):
            y0, x0, cover = _line_cover(s, (height, width))
            if cover.size:
                _blend(rgba, y0, x0, cover, s.color)
        elif isinstance(s, Text):
            mask, start, baseline = text_mask(s.text, s.size)
            w = measure_text(s.text, s.size)[0]
            left = s.x - {"left": 0.0, "middle": w / 2.0, "right": w}[s.anchor]
            x, y = round(left) - start, round(s.y) - baseline
            mx, my = max(0, -x), max(0, -y)
            if x + mask.shape[1] > 0 and y + mask.shape[0] > 0 and x < width and y < height:
                _blend(rgba, y + my, x + mx, mask[my:, mx:], s.color)


def burn(
    path: Path,
    shapes: Sequence[Shape],
    widen: int = 0,
    fill: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
) -> None:
    """Draw ``shapes`` into the PNG at ``path`` (8 or 16 bits, RGB or RGBA), rewritten in
    place without metadata; ``widen`` pixels of ``fill`` (display RGBA 0..1) added right of
    the picture first."""
    from .png import read_png, write_png

    image = read_png(path)
    scale = 65535.0 if image.dtype == np.uint16 else 255.0
    channels = image.shape[-1]
    rgba = np.ones((*image.shape[:2], 4), dtype=np.float64)
    rgba[..., : min(channels, 3)] = image[..., :3] / scale
    if channels == 4:
        rgba[..., 3] = image[..., 3] / scale
    elif channels < 3:  # grey
        rgba[..., :3] = image[..., :1] / scale
    if widen:
        strip = np.empty((rgba.shape[0], widen, 4))
        strip[...] = fill
        rgba = np.concatenate([rgba, strip], axis=1)
    composite(rgba, shapes)
    out = np.rint(rgba[..., : max(channels, 3) if channels != 2 else 4] * scale)
    write_png(path, out.astype(image.dtype))

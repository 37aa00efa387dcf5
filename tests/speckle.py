"""Speckle: isolated dots in a render, measured against each pixel's 3x3 median.

A silhouette pixel (some channel below :data:`WHITE_THRESHOLD`: the picture on its white
background) is a speckle dot where it differs from the median of its 3x3 neighbourhood by
more than :data:`SPECKLE_LEVELS` (40/255). The measure is the dots' share of the silhouette.

Two choices make it count dots rather than drawing (both can be switched to the literal
reading for comparison):

- ``channels="mean"``: the difference is the mean of the three channels' absolute
  differences (as the seed test's "mean colour difference"); ``"max"`` takes the largest
  channel, which also counts every corner of a sharp colour boundary at one sample per pixel;
- ``edges=False``: only pixels whose whole 3x3 neighbourhood lies in the silhouette can be
  dots; at the silhouette's outline the median is often the background, and an anti-aliased
  outline pixel is not a dot.

Used by tests/test_combined_speckle.py, tests/test_surface_look.py and benchmarks/combined.py.
Plain numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SPECKLE_LEVELS", "WHITE_THRESHOLD", "median3", "speckle", "speckle_mask"]

SPECKLE_LEVELS = 40.0
WHITE_THRESHOLD = 250.0


def median3(values: np.ndarray) -> np.ndarray:
    """Each pixel's median over its 3x3 neighbourhood, per channel (edges replicated)."""
    values = np.asarray(values, dtype=np.float64)
    pad = ((1, 1), (1, 1)) + ((0, 0),) * (values.ndim - 2)
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(values, pad, mode="edge"),
                                                       (3, 3), axis=(0, 1))  # fmt: skip
    return np.median(windows.reshape(*values.shape, 9), axis=-1)


def silhouette(rgb: np.ndarray) -> np.ndarray:
    """The picture's pixels: some channel below :data:`WHITE_THRESHOLD`."""
    return np.asarray(rgb)[..., :3].min(axis=-1) < WHITE_THRESHOLD


def speckle_mask(
    rgb: np.ndarray, levels: float = SPECKLE_LEVELS, *, channels: str = "mean",
    edges: bool = False,
) -> np.ndarray:  # fmt: skip
    """The speckle dots of an RGB image in 8-bit levels (rows, cols, 3 or 4)."""
    rgb = np.asarray(rgb, dtype=np.float64)[..., :3]
    diff = np.abs(rgb - median3(rgb))
    far = (diff.mean(axis=-1) if channels == "mean" else diff.max(axis=-1)) > levels
    inside = silhouette(rgb) if edges else _eroded(silhouette(rgb))
    return far & inside


def _eroded(mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` whose whole 3x3 neighbourhood is in ``mask`` (outside is not)."""
    padded = np.pad(mask, 1, constant_values=False)
    h, w = mask.shape
    out = np.ones_like(mask)
    for dy in range(3):
        for dx in range(3):
            out &= padded[dy : dy + h, dx : dx + w]
    return out


def speckle(
    rgb: np.ndarray, levels: float = SPECKLE_LEVELS, *, channels: str = "mean",
    edges: bool = False,
) -> float:  # fmt: skip
    """The speckle dots' share (0..1) of the silhouette's pixels."""
    dots = speckle_mask(rgb, levels, channels=channels, edges=edges)
    return float(dots.sum() / max(1, silhouette(rgb).sum()))

"""Colour conversion: the one place the project turns colours from one space into another.

Conventions: colours in colour tables, the manifest and the user interface are *sRGB* in 0..1
(display-referred, what a colour picker shows). Blender shader inputs want *linear* (scene-
referred) values, so convert with :func:`srgb_to_linear` right before handing a colour to a
shader, and never anywhere else.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = [
    "distinct_colors",
    "linear_to_srgb",
    "rgb255_to_unit",
    "srgb_to_linear",
]

# IEC 61966-2-1 (sRGB) transfer function constants.
_SRGB_KNEE = 0.04045
_LINEAR_KNEE = 0.0031308
_SLOPE = 12.92
_OFFSET = 0.055
_GAMMA = 2.4


def _is_scalar(c: Any) -> bool:
    return isinstance(c, int | float | np.number) or (isinstance(c, np.ndarray) and c.ndim == 0)


def _srgb_to_linear_array(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float64)
    # np.maximum keeps the power branch away from negative bases (np.where evaluates both).
    curve = ((np.maximum(c, _SRGB_KNEE) + _OFFSET) / (1.0 + _OFFSET)) ** _GAMMA
    return np.where(c <= _SRGB_KNEE, c / _SLOPE, curve)


def _linear_to_srgb_array(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float64)
    curve = (1.0 + _OFFSET) * np.maximum(c, _LINEAR_KNEE) ** (1.0 / _GAMMA) - _OFFSET
    return np.where(c <= _LINEAR_KNEE, c * _SLOPE, curve)


def _apply(curve: Any, c: Any) -> Any:
    """``curve`` (an array function) on a float, a tuple or list, or an array, keeping the kind:
    a float gives a float, a tuple or list a tuple of floats, an array a float64 array."""
    if _is_scalar(c):
        return float(curve(np.float64(c)))
    if isinstance(c, tuple | list):
        return tuple(float(v) for v in curve(np.asarray(c, dtype=np.float64)))
    return curve(c)


def srgb_to_linear(c):
    """sRGB-encoded value(s) in 0..1 to linear light (IEC 61966-2-1 piecewise curve).

    Accepts a float (returns a float), a tuple or list (returns a tuple of floats) or a numpy
    array of any shape (returns a float64 array of the same shape).
    """
    return _apply(_srgb_to_linear_array, c)


def linear_to_srgb(c):
    """Linear-light value(s) to sRGB encoding (inverse of :func:`srgb_to_linear`).

    Accepts a float (returns a float), a tuple or list (returns a tuple of floats) or a numpy
    array of any shape (returns a float64 array of the same shape).
    """
    return _apply(_linear_to_srgb_array, c)


def rgb255_to_unit(r: float, g: float, b: float) -> tuple[float, float, float]:
    """8-bit style channel values (0..255) to sRGB floats in 0..1 (no transfer curve applied)."""
    return (float(r) / 255.0, float(g) / 255.0, float(b) / 255.0)


# --- Oklab: a perceptual space in which Euclidean distance approximates visual difference. ---

_RGB_TO_LMS = np.array(
    [
        [0.4122214708, 0.5363325363, 0.0514459929],
        [0.2119034982, 0.6806995451, 0.1073969566],
        [0.0883024619, 0.2817188376, 0.6299787005],
    ]
)
_LMS_TO_LAB = np.array(
    [
        [0.2104542553, 0.7936177850, -0.0040720468],
        [1.9779984951, -2.4285922050, 0.4505937099],
        [0.0259040371, 0.7827717662, -0.8086757660],
    ]
)
_LAB_TO_LMS = np.array(
    [
        [1.0, 0.3963377774, 0.2158037573],
        [1.0, -0.1055613458, -0.0638541728],
        [1.0, -0.0894841775, -1.2914855480],
    ]
)
_LMS_TO_RGB = np.array(
    [
        [4.0767416621, -3.3077115913, 0.2309699292],
        [-1.2684380046, 2.6097574011, -0.3413193965],
        [-0.0041960863, -0.7034186147, 1.7076147010],
    ]
)


def srgb_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """sRGB (…, 3) in 0..1 to Oklab (…, 3)."""
    lin = _srgb_to_linear_array(np.asarray(rgb, dtype=np.float64))
    lms = np.cbrt(lin @ _RGB_TO_LMS.T)
    return lms @ _LMS_TO_LAB.T


def oklab_to_linear(lab: np.ndarray) -> np.ndarray:
    """Oklab (…, 3) to linear sRGB (…, 3), not clipped to the gamut."""
    lms = (np.asarray(lab, dtype=np.float64) @ _LAB_TO_LMS.T) ** 3
    return lms @ _LMS_TO_RGB.T


# --- Distinct colours ---

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # radians, ≈ 137.5°
_R2_A = 0.7548776662466927  # R2 low-discrepancy sequence (1/plastic number and its square)
_R2_B = 0.5698402909980532
_L_MIN, _L_MAX = 0.56, 0.84  # Oklab lightness range: clear of near-black and near-white
_C_MIN, _C_MAX = 0.09, 0.20  # Oklab chroma range: clearly coloured, no greys
_MIN_POOL = 2048
# Farthest-point sampling costs pool x picks: beyond this many colours (cell segmentations with
# 10,000 labels) the rest come from the low-discrepancy candidate sequence in order.
_FARTHEST_POINT_MAX = 512


def _candidate_pool(size: int) -> tuple[np.ndarray, np.ndarray]:
    """A deterministic pool of in-gamut, clearly coloured candidates: (Oklab, sRGB) arrays."""
    i = np.arange(size, dtype=np.float64)
    hue = i * _GOLDEN_ANGLE
    lightness = _L_MIN + (_L_MAX - _L_MIN) * np.mod(0.5 + i * _R2_A, 1.0)
    chroma = _C_MIN + (_C_MAX - _C_MIN) * np.mod(0.5 + i * _R2_B, 1.0)
    # Reduce chroma (keeping hue and lightness) until the colour fits in the sRGB gamut.
    best = np.full(size, np.nan)
    for factor in np.linspace(1.0, 0.3, 15):
        c = chroma * factor
        lab = np.stack([lightness, c * np.cos(hue), c * np.sin(hue)], axis=-1)
        lin = oklab_to_linear(lab)
        fits = np.all((lin >= -1e-9) & (lin <= 1.0 + 1e-9), axis=-1) & np.isnan(best)
        best[fits] = c[fits]
    keep = ~np.isnan(best) & (best >= _C_MIN * 0.6)
    c = best[keep]
    lab = np.stack([lightness[keep], c * np.cos(hue[keep]), c * np.sin(hue[keep])], axis=-1)
    srgb = np.clip(_linear_to_srgb_array(np.clip(oklab_to_linear(lab), 0.0, 1.0)), 0.0, 1.0)
    return srgb_to_oklab(srgb), srgb


def distinct_colors(
    n: int, avoid: Iterable[tuple[float, float, float]] = ()
) -> list[tuple[float, float, float]]:
    """``n`` deterministic, visually distinct sRGB colours (0..1), none near white or black.

    Candidates are golden-angle hues with varied lightness and chroma; they are picked by
    farthest-point sampling in the perceptual Oklab space, so every new colour is as far as
    possible from the colours already picked and from every colour in ``avoid``. Past 512
    colours the remaining ones follow the candidate sequence (linear time: 10,000 colours for a
    cell segmentation take milliseconds). The result for ``n`` is a prefix of the result for
    ``n + 1`` (same ``avoid``).
    """
    n = int(n)
    if n < 0:
        raise ValueError(f"distinct_colors: n must be >= 0, got {n}")
    if n == 0:
        return []
    sampled = min(n, _FARTHEST_POINT_MAX)
    pool_lab, pool_srgb = _candidate_pool(max(_MIN_POOL, 4 * sampled))
    avoid_arr = np.asarray([tuple(map(float, a))[:3] for a in avoid], dtype=np.float64)
    if avoid_arr.size:
        avoid_lab = srgb_to_oklab(np.clip(avoid_arr.reshape(-1, 3), 0.0, 1.0))
        # Min distance of every candidate to the avoided colours (chunked to bound memory).
        min_dist = np.full(len(pool_lab), np.inf)
        for start in range(0, len(avoid_lab), 256):
            chunk = avoid_lab[start : start + 256]
            d = np.linalg.norm(pool_lab[:, None, :] - chunk[None, :, :], axis=-1)
            min_dist = np.minimum(min_dist, d.min(axis=1))
    else:
        min_dist = np.full(len(pool_lab), np.inf)
    picked: list[int] = []
    for _ in range(sampled):
        idx = 0 if not picked and not avoid_arr.size else int(np.argmax(min_dist))
        picked.append(idx)
        d = np.linalg.norm(pool_lab - pool_lab[idx], axis=-1)
        min_dist = np.minimum(min_dist, d)
        min_dist[idx] = -1.0  # never pick the same candidate twice
    chosen = [pool_srgb[i] for i in picked]
    if n > sampled:
        chosen += list(_sequence_colors(n - sampled, len(pool_lab), set(picked)))
    return [tuple(float(v) for v in c) for c in chosen]


def _sequence_colors(count: int, sampled_pool: int, picked: set[int]) -> np.ndarray:
    """``count`` more candidates in sequence order, skipping the ones already picked."""
    size = 2 * (sampled_pool + count)
    while True:
        _, srgb = _candidate_pool(size)
        rest = [i for i in range(len(srgb)) if i not in picked]
        if len(rest) >= count:
            return srgb[rest[:count]]
        size *= 2

"""Anti-aliasing of a structure's indicator function: a separable, normalised Gaussian.

Written with numpy alone (no scipy) so the Blender extension needs no extra wheel. The kernel is
normalised and the input is padded by its radius, so the sum of the values is preserved exactly:
a structure's optical depth does not change with smoothing.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import ArgumentError

DEFAULT_SMOOTH = 0.6  # voxels: smooth sub-voxel boundaries, keeps thin structures
#: The strongest smoothing taken: sigma 10 already blurs a structure over ~60 voxels, and the
#: padding (30 voxels a side) grows every structure's box; more would only exhaust memory.
MAX_SMOOTH = 10.0
MIN_TAP = 0.01  # taps weighing less than 1 % of the centre tap are dropped


def check_smooth(sigma: float) -> float:
    """``sigma`` if it is a usable smoothing (0..MAX_SMOOTH voxels); ArgumentError (exit 2) else."""
    if not math.isfinite(sigma) or not 0.0 <= sigma <= MAX_SMOOTH:
        raise ArgumentError(
            f"--smooth {sigma:g}: give 0 (hard edges) or a sigma in voxels up to {MAX_SMOOTH:g}"
        )
    return float(sigma)


@functools.cache
def gaussian_kernel(sigma: float) -> np.ndarray:
    """The normalised 1D Gaussian taps (float32) for sigma in voxels; [1.0] for sigma <= 0.

    The kernel keeps the taps of at least MIN_TAP of the centre weight (at sigma 0.6 that is
    three taps: the next one would weigh 0.4 %), and at least one on each side.
    """
    if sigma <= 0:
        return np.ones(1, dtype=np.float32)
    radius = max(1, int(sigma * np.sqrt(-2.0 * np.log(MIN_TAP))))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return (k / k.sum()).astype(np.float32)


def kernel_radius(sigma: float) -> int:
    """How many voxels the smoothing spreads a value along each axis."""
    return len(gaussian_kernel(sigma)) // 2


def smooth(volume: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smooth a float32 3D array along each axis (zero outside); returns a new array.

    The array must already be padded by ``kernel_radius(sigma)`` where values must not be lost.
    """
    taps = gaussian_kernel(sigma)
    if len(taps) == 1:
        return volume.copy()
    out = volume
    for axis in range(3):
        out = _smooth_axis(out, taps, axis)
    return out


def _smooth_axis(a: np.ndarray, taps: np.ndarray, axis: int) -> np.ndarray:
    radius = len(taps) // 2
    n = a.shape[axis]
    out = a * taps[radius]
    tmp = np.empty_like(a)
    for t in range(1, radius + 1):
        if t >= n:
            break
        w = taps[radius + t]
        # out[x] += w * (a[x - t] + a[x + t]), with zero beyond the edges: pairs in the middle,
        # single neighbours in the t planes at each end.
        if 2 * t < n:
            pair = tmp[_slices(axis, 0, n - 2 * t)]
            np.add(a[_slices(axis, 0, n - 2 * t)], a[_slices(axis, 2 * t, n)], out=pair)
            pair *= w
            out[_slices(axis, t, n - t)] += pair
        edge = min(t, n - t)
        out[_slices(axis, 0, edge)] += w * a[_slices(axis, t, t + edge)]
        out[_slices(axis, n - edge, n)] += w * a[_slices(axis, n - t - edge, n - t)]
    return out


def _slices(axis: int, start: int, stop: int) -> tuple[slice, ...]:
    s = [slice(None)] * 3
    s[axis] = slice(start, stop)
    return tuple(s)

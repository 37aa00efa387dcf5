"""Anti-aliasing of a structure's indicator function: a separable, normalised Gaussian.

Written with numpy alone (no scipy) so the Blender extension needs no extra wheel. The kernel is
normalised and the input is padded by its radius, so the sum of the values is preserved exactly:
a structure's optical depth does not change with smoothing.
"""

from __future__ import annotations

import functools

import numpy as np

TRUNCATE = 3.0  # kernel radius in standard deviations


@functools.cache
def gaussian_kernel(sigma: float) -> np.ndarray:
    """The normalised 1D Gaussian taps (float32) for sigma in voxels; [1.0] for sigma <= 0."""
    if sigma <= 0:
        return np.ones(1, dtype=np.float32)
    radius = max(1, int(np.ceil(TRUNCATE * sigma)))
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
    for offset in range(1, radius + 1):
        if offset >= n:
            break
        w = taps[radius + offset]
        # out[x] += w * (a[x + offset] + a[x - offset]), zero beyond the edges
        hi = _slices(axis, offset, n)
        lo = _slices(axis, 0, n - offset)
        t_hi = tmp[lo]
        np.multiply(a[hi], w, out=t_hi)
        out[lo] += t_hi
        np.multiply(a[lo], w, out=t_hi)
        out[hi] += t_hi
    return out


def _slices(axis: int, start: int, stop: int) -> tuple[slice, ...]:
    s = [slice(None)] * 3
    s[axis] = slice(start, stop)
    return tuple(s)

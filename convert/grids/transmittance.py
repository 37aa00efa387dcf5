"""Transmittance through a coarse extinction array: the optical depth towards a direction (one
sweep over the slices of the dominant axis, from the light's side) and the sky's visibility
(the mean transmittance over directions spread evenly on the sphere, marched at half the
resolution where the array is large). :mod:`.shadow` lights the combined volume with them.
No bpy here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["ORDER_THINNING", "SKY_DIRECTIONS", "optical_depth", "sky", "sky_directions"]

#: Order i of the scattering sees the volume thinned by ``ORDER_THINNING**i`` (light spreads
#: around what blocks it: Wrenninge 2015's b).
ORDER_THINNING = 0.5
#: How many directions the sky's visibility is averaged over (evenly spread on the sphere:
#: six along the axes would see a flat face as 1/6 open where it is 1/2).
SKY_DIRECTIONS = 32
#: The sky is marched at half the coarse resolution where the coarse array is at least this
#: many voxels along every axis.
SKY_HALVING_FROM = 64


def optical_depth(sigma: np.ndarray, toward: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Optical depth from every voxel of ``sigma`` (per mm) towards the direction ``toward``
    (index axes), out of the array: one sweep over the slices of the dominant axis from the
    light's side. ``axes``: the index-to-mm matrix (3x3, column vectors) of ``sigma``."""
    u = np.asarray(toward, np.float64)
    a = int(np.argmax(np.abs(u)))
    others = [k for k in range(3) if k != a]
    v = u / abs(u[a])  # one slice towards the light
    length = float(np.linalg.norm(np.asarray(axes) @ v))  # mm per slice step
    s = np.moveaxis(sigma, a, 0).astype(np.float32, copy=False)
    offsets = v[others]
    base = np.floor(offsets).astype(int)
    frac = offsets - base
    pad = int(np.max(np.abs(base))) + 2
    weights = [((0, 0), (1 - frac[0]) * (1 - frac[1])), ((1, 0), frac[0] * (1 - frac[1])),
               ((0, 1), (1 - frac[0]) * frac[1]), ((1, 1), frac[0] * frac[1])]  # fmt: skip
    n0, n1 = s.shape[1], s.shape[2]
    tau = np.zeros_like(s)
    order = range(s.shape[0] - 1, -1, -1) if u[a] > 0 else range(s.shape[0])
    previous = None
    half = np.float32(0.5 * length)
    for n in order:
        here = s[n] * half
        if previous is None:
            tau[n] = here
        else:
            padded = np.pad(previous, pad)
            shifted = np.zeros((n0, n1), np.float32)
            for (db, dc), w in weights:
                if w:
                    b0, c0 = pad + base[0] + db, pad + base[1] + dc
                    shifted += np.float32(w) * padded[b0 : b0 + n0, c0 : c0 + n1]
            tau[n] = shifted + here
        previous = tau[n] + here  # the depth from this slice's far side (the light's)
    return np.moveaxis(tau, 0, a)


def sky_directions(n: int = SKY_DIRECTIONS) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (a Fibonacci lattice), n x 3."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z * z)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _halve(a: np.ndarray) -> np.ndarray:
    """Block means of 2 x 2 x 2 voxels (the last layer repeated where a size is odd)."""
    a = np.pad(a, [(0, n % 2) for n in a.shape], mode="edge")
    x, y, z = (n // 2 for n in a.shape)
    return a.reshape(x, 2, y, 2, z, 2).mean(axis=(1, 3, 5))


def _double(a: np.ndarray, shape: Sequence[int]) -> np.ndarray:
    """Linear interpolation of ``a`` (its first three axes) back onto the lattice it was
    halved from, of ``shape``."""
    for axis, n in enumerate(shape):
        pos = np.clip((np.arange(n) + 0.5) / 2 - 0.5, 0, a.shape[axis] - 1)
        i0 = np.floor(pos).astype(int)
        i1 = np.minimum(i0 + 1, a.shape[axis] - 1)
        w = (pos - i0).astype(np.float32).reshape([n if k == axis else 1 for k in range(a.ndim)])
        a = np.take(a, i0, axis) * (1 - w) + np.take(a, i1, axis) * w
    return a


def sky(sigma: np.ndarray, axes: np.ndarray, orders: int) -> np.ndarray:
    """The sky's visibility per scattering order, (orders, X, Y, Z): the mean transmittance
    over :data:`SKY_DIRECTIONS` directions, marched at half the resolution where the array
    is large (it varies slowly) and interpolated back."""
    half = min(sigma.shape) >= SKY_HALVING_FROM
    coarse, step = (_halve(sigma), axes * 2) if half else (sigma, axes)
    directions = sky_directions()
    out = np.zeros((orders, *coarse.shape), np.float32)
    for toward in directions:  # spread evenly in mm; each swept along the index axes
        tau = optical_depth(coarse, np.linalg.solve(step, toward), step)
        for i in range(orders):
            out[i] += np.exp(-np.float32(ORDER_THINNING**i) * tau)
    out /= len(directions)
    if not half:
        return out
    return np.moveaxis(_double(np.moveaxis(out, 0, -1), sigma.shape), -1, 0)

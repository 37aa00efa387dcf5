"""Generated label fields and intensity images of the kinds people have (tests and benchmarks).

All are indexed [i, j, k], deterministic for a given seed, and numpy only.
"""

from __future__ import annotations

import numpy as np


def intensity_image(
    n: int = 96, seed: int = 0, dtype=np.int16, amplitude: float = 1000.0
) -> np.ndarray:
    """A T1-like head: a bright smooth blob with tissue texture and noise, air 0 outside.

    The noise is 2 % of ``amplitude``, so the number of grey levels grows with it (about 1,200
    at the default, 6,000 at 5,000 on an MNI-sized grid).
    """
    rng = np.random.default_rng(seed)
    g = np.mgrid[:n, :n, :n] / n - 0.5
    r2 = (g**2).sum(0)
    head = amplitude * (np.exp(-r2 / 0.08) + 0.2 * np.sin(40 * g[0]) * np.cos(30 * g[1]))
    head = head + rng.normal(0, 0.02 * amplitude, head.shape)
    head[r2 > 0.2] = 0
    if np.dtype(dtype) == np.uint8:
        head = head / 5
    return np.clip(np.rint(head), 0, np.iinfo(dtype).max).astype(dtype)


def _spherical(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radius (voxels), polar and azimuth angles of every voxel about the volume's centre."""
    g = np.mgrid[:n, :n, :n].astype(np.float32) - (n - 1) / 2
    r = np.sqrt((g**2).sum(0))
    theta = np.arccos(np.clip(g[2] / np.maximum(r, 1e-6), -1, 1))
    phi = np.arctan2(g[1], g[0])
    return r, theta, phi


def parcellated_ball(n: int = 120, rings: int = 20, sectors: int = 20, shells: int = 3):
    """An atlas of ``rings x sectors x shells`` parcels (1,200 by default) filling a ball."""
    r, theta, phi = _spherical(n)
    radius = 0.45 * n
    ring = np.minimum((theta / np.pi * rings).astype(np.int32), rings - 1)
    sector = np.minimum(((phi + np.pi) / (2 * np.pi) * sectors).astype(np.int32), sectors - 1)
    shell = np.minimum((r / radius * shells).astype(np.int32), shells - 1)
    labels = 1 + shell * rings * sectors + ring * sectors + sector
    labels[r >= radius] = 0
    return labels.astype(np.int32)


def cortical_ribbon(n: int = 120, parcels_per_ring: int = 40, rings: int = 25, thickness=3.0):
    """A thin shell (``thickness`` voxels) split into 1,000 parcels, like a cortical atlas."""
    r, theta, phi = _spherical(n)
    outer = 0.45 * n
    ring = np.minimum((theta / np.pi * rings).astype(np.int32), rings - 1)
    sector = np.minimum(
        ((phi + np.pi) / (2 * np.pi) * parcels_per_ring).astype(np.int32), parcels_per_ring - 1
    )
    labels = 1 + ring * parcels_per_ring + sector
    labels[(r >= outer) | (r < outer - thickness)] = 0
    return labels.astype(np.int16)


def cells(n: int = 256, count: int = 10_000, seed: int = 0) -> np.ndarray:
    """``count`` compact cells (balls of radius 3-5 voxels) on a jittered grid, labels 1..count."""
    rng = np.random.default_rng(seed)
    per_axis = int(np.ceil(count ** (1 / 3)))
    pitch = n / per_axis
    spots = np.stack(np.meshgrid(*[np.arange(per_axis)] * 3, indexing="ij"), -1).reshape(-1, 3)
    spots = spots[rng.permutation(len(spots))[:count]]
    centres = (spots + 0.5) * pitch + rng.uniform(-1.5, 1.5, spots.shape)
    radii = rng.uniform(3.0, 5.0, count)
    labels = np.zeros((n, n, n), np.uint16 if count < 65536 else np.uint32)
    offsets = np.arange(-5, 6)
    box = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), -1).reshape(-1, 3)
    for label, (centre, radius) in enumerate(zip(centres, radii, strict=True), start=1):
        base = np.rint(centre).astype(int)
        pts = base + box
        keep = ((pts - centre) ** 2).sum(1) <= radius**2
        pts = pts[keep & np.all((pts >= 0) & (pts < n), axis=1)]
        labels[pts[:, 0], pts[:, 1], pts[:, 2]] = label
    return labels


def moving_cube(
    shape: tuple[int, int, int] = (16, 12, 10), count: int = 5, start=(2, 3, 4), size: int = 3
) -> np.ndarray:
    """A label field over time, [i, j, k, t]: a cube of label 1 moving one voxel along i and
    along j per time point (uint8)."""
    labels = np.zeros((*shape, count), np.uint8)
    for t in range(count):
        i, j, k = start[0] + t, start[1] + t, start[2]
        labels[i : i + size, j : j + size, k : k + size, t] = 1
    return labels

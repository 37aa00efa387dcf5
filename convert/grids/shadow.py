"""Lit shading as emission-absorption: the light that reaches each voxel, precomputed.

Path-traced lit shading scatters light: a Principled Volume of extinction sigma and albedo c
lit by a sun of irradiance E (W/m^2, Blender's sun strength times its colour) and a world of
radiance W. Its single scattering, with the isotropic phase function 1/(4 pi), emits per mm

    sigma c (E T_sun / (4 pi) + W V)

where T_sun is the transmittance from the point towards the sun through the volume and V the
mean transmittance towards the world (the sky's visibility, ambient occlusion). Rendered as
emission-absorption with that emission, the volume shows the same picture without a single
scattered ray: no light samples, no noise, the emission render's cost.

The combined volume already holds sigma (``extinction``) and sigma c (``emission``), so one
grid more completes it: ``light`` (RGB), the bracket above, and the shader multiplies
``emission`` by it. Multiple scattering (the two volume bounces of the traced preset) brightens
the interior; it is approximated by octaves (Wrenninge, *Art-directable multiple volumetric
scattering*, 2015): order i is the light of the volume thinned by ``ORDER_THINNING**i``,
weighted by ``(ESCAPE * albedo)**i`` (per colour channel: a pale structure glows more than a
dark one), for i up to the traced preset's volume bounces. Measured on the seed scene against
a 64-sample path-traced render: single scattering alone (one order) is 17-22/255 too dark.

How: the extinction and emission (cut by the clips, with the structures exempt from them) are
averaged
into a coarse dense array of at most :data:`MAX_COARSE_VOXELS`; the optical depth towards a
direction is one sweep over its slices, from the light's side: each slice takes the previous
slice's depth, shifted by the direction's offset (bilinear), plus the trapezoid of its own
extinction. T_sun is a sweep towards each sun, V the mean of sweeps towards
:data:`SKY_DIRECTIONS` directions spread over the sphere.
The light grid is stored at the coarse resolution (its own transform), active where the
extinction is, dilated by two coarse voxels so trilinear lookups never fall off its edge.
No bpy here.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..vdb import openvdb
from .blocks import block_matrix, block_mean
from .combine import (
    EMISSION_EXEMPT_GRID,
    EMISSION_GRID,
    EXTINCTION_EXEMPT_GRID,
    EXTINCTION_GRID,
    channel_grids,
    index_matrix,
    write_grids,
)
from .transmittance import (
    ORDER_THINNING,
    SKY_DIRECTIONS,
    SKY_HALVING_FROM,
    optical_depth,
    sky,
)

__all__ = [
    "LIGHT_GRID",
    "Clip",
    "Coarse",
    "LightGrid",
    "Lighting",
    "Sun",
    "coarse_grids",
    "light_file",
    "light_key",
    "optical_depth",
    "write_light_grid",
]

LIGHT_GRID = "light"
#: Bump when what the light grid holds changes: old lit files are never reused.
FORMAT_VERSION = 2
#: The coarse arrays' size at most (voxels): 16 MB per scalar array; the light's sums (RGB,
#: per scattering order) take about 15 such arrays while they are computed.
MAX_COARSE_VOXELS = 4_000_000
#: Multiple scattering by octaves (Wrenninge 2015): order i sees the volume thinned by
#: ``ORDER_THINNING**i`` (:mod:`.transmittance`) and is weighted by ``(ESCAPE * albedo)**i``:
#: the share of light scattered again (the albedo) that heads out of the volume rather than
#: deeper in (about half, near a surface).
ESCAPE = 0.5
#: The fine voxels read at a time while averaging (bytes of one slab, RGB).
SLAB_BYTES = 64 * 2**20

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Sun:
    """A sun light: the unit direction towards it (atlas mm axes) and its RGB irradiance."""

    toward: Vec3
    irradiance: Vec3


@dataclass(frozen=True)
class Clip:
    """A clip as the shader evaluates it: ``matrix`` (4x4, column vectors) takes atlas mm to
    the clip's local space; a plane keeps local z >= 0, a box keeps local [-1, 1]^3;
    ``invert`` keeps the other side."""

    kind: str
    invert: bool
    matrix: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class Lighting:
    """What lights the volume: suns and the world's radiance (RGB), and the scattering orders
    (1 + the volume bounces)."""

    suns: tuple[Sun, ...]
    world: Vec3
    orders: int = 3
    clips: tuple[Clip, ...] = field(default=())


@dataclass(frozen=True)
class LightGrid:
    """What :func:`write_light_grid` wrote."""

    path: Path
    factor: int
    coarse_shape: tuple[int, int, int]
    seconds: float


def light_key(combined_key: str, lighting: Lighting) -> str:
    """A hash of the combined grids' key and everything the light grid depends on."""
    plain = json.dumps(lighting, default=_plain)
    rounded = json.loads(plain, parse_float=lambda s: round(float(s), 6))
    model = [FORMAT_VERSION, MAX_COARSE_VOXELS, ORDER_THINNING, ESCAPE, SKY_DIRECTIONS,
             SKY_HALVING_FROM]  # fmt: skip
    text = json.dumps([model, combined_key, rounded], sort_keys=True)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:20]


def _plain(value: object) -> object:
    return value.__dict__


def light_file(combined: Path, key: str) -> Path:
    """Where the lit grids of ``key`` live: beside the combined file they extend."""
    return combined.with_name(f"{combined.stem}-lit-{key}.vdb")


def _keep(clips: Sequence[Clip], points_mm: np.ndarray) -> np.ndarray:
    """1 where every clip keeps the point (N x 3 atlas mm), else 0, as the shader decides."""
    keep = np.ones(len(points_mm), bool)
    homogeneous = np.c_[points_mm, np.ones(len(points_mm))]
    for clip in clips:
        local = homogeneous @ np.array(clip.matrix).T
        if clip.kind == "plane":
            inside = local[:, 2] >= 0.0
        else:
            inside = np.all(np.abs(local[:, :3]) <= 1.0, axis=1)
        keep &= inside != clip.invert
    return keep.astype(np.float32)


@dataclass
class Coarse:
    """The combined grids averaged into coarse dense arrays (what the clips keep)."""

    sigma: np.ndarray  # extinction per mm, (X, Y, Z)
    emission: np.ndarray  # sigma times colour, (X, Y, Z, 3)
    lo: np.ndarray  # the fine index of coarse voxel (0, 0, 0)'s first fine voxel
    factor: int
    matrix: np.ndarray  # the fine grids' index-to-mm matrix (4x4, column vectors)

    @property
    def albedo(self) -> np.ndarray:
        """The colour (scattering albedo) per coarse voxel, (X, Y, Z, 3), 0 where empty."""
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self.emission / self.sigma[..., None]
        return np.clip(np.nan_to_num(out, nan=0.0, posinf=0.0), 0.0, 1.0)


def _factor(size: np.ndarray) -> int:
    factor = max(1, math.ceil((float(np.prod(size)) / MAX_COARSE_VOXELS) ** (1 / 3)))
    while np.prod(-(-size // factor)) > MAX_COARSE_VOXELS:
        factor += 1
    return factor


def _target(c: Coarse, name: str) -> np.ndarray | None:
    """The coarse array (a view) a combined grid called ``name`` is averaged into."""
    if name in (EXTINCTION_GRID, EXTINCTION_EXEMPT_GRID):
        return c.sigma
    for emission in (EMISSION_GRID, EMISSION_EXEMPT_GRID):
        for n, channel in enumerate(channel_grids(emission)):
            if name == channel:
                return c.emission[..., n]
    return None


def coarse_grids(grids: dict[str, object], clips: Sequence[Clip]) -> Coarse:
    """``extinction`` and ``emission`` cut by ``clips`` plus their ``*_exempt`` grids,
    block-averaged by the smallest whole factor that fits :data:`MAX_COARSE_VOXELS`, read a
    slab of ``factor`` fine voxels at a time."""
    boxes = [g.evalActiveVoxelBoundingBox() for g in grids.values() if not g.empty()]  # type: ignore[attr-defined]
    lo = np.min([b[0] for b in boxes], axis=0)
    size = np.max([b[1] for b in boxes], axis=0) + 1 - lo
    factor = _factor(size)
    shape = tuple(int(n) for n in -(-size // factor))
    m = index_matrix(next(iter(grids.values())))
    out = Coarse(np.zeros(shape, np.float32), np.zeros((*shape, 3), np.float32), lo, factor, m)
    fine_layer = shape[1] * shape[2] * factor**3 * 16  # bytes of one coarse layer's slab
    layers = max(1, min(shape[0], SLAB_BYTES // fine_layer))
    for c0 in range(0, shape[0], layers):
        n = min(layers, shape[0] - c0)
        keep = None
        if clips:
            index = np.stack(np.meshgrid(np.arange(c0, c0 + n), np.arange(shape[1]),
                                         np.arange(shape[2]), indexing="ij"), -1)  # fmt: skip
            centres = (index + 0.5) * factor - 0.5 + lo  # fine index of the centres
            keep = _keep(clips, centres.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3])
            keep = keep.reshape(n, *shape[1:])
        ijk = tuple(int(v) for v in (lo[0] + c0 * factor, lo[1], lo[2]))
        fine = (n * factor, shape[1] * factor, shape[2] * factor)
        for name, grid in grids.items():
            target = _target(out, name)
            if target is None or grid.empty():  # type: ignore[attr-defined]
                continue
            slab = np.zeros(fine, np.float32)
            grid.copyToArray(slab, ijk=ijk)  # type: ignore[attr-defined]
            coarse = block_mean(slab, factor)
            if keep is not None and "_exempt" not in name:
                coarse *= keep
            target[c0 : c0 + n] += coarse
    return out


def _dilate(mask: np.ndarray, steps: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(steps):
        grown = out.copy()
        for axis in range(3):
            grown |= np.roll(out, 1, axis) | np.roll(out, -1, axis)
        out = grown
    return out


def _light(c: Coarse, lighting: Lighting, axes: np.ndarray) -> np.ndarray:
    """The light grid's values (X, Y, Z, 3): order i of the scattering, lit through the volume
    thinned by ``ORDER_THINNING**i``, weighted by ``(ESCAPE * albedo)**i``, summed. Kept as
    scalar arrays per order and light until the colours are applied, channel by channel."""
    orders = max(1, lighting.orders)
    #: per order: (transmittance array, RGB it carries) of each sun and of the sky
    lit: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in range(orders)]
    for sun in lighting.suns:
        tau = optical_depth(c.sigma, np.linalg.solve(axes, np.asarray(sun.toward)), axes)
        rgb = np.asarray(sun.irradiance, np.float32) / np.float32(4 * math.pi)
        for i in range(orders):
            lit[i].append((np.exp(-np.float32(ORDER_THINNING**i) * tau), rgb))
    if any(lighting.world):
        seen = sky(c.sigma, axes, orders)
        for i in range(orders):
            lit[i].append((seen[i], np.asarray(lighting.world, np.float32)))
    albedo = c.albedo
    light = np.zeros((*c.sigma.shape, 3), np.float32)
    for ch in range(3):
        gain = np.float32(ESCAPE) * albedo[..., ch]
        weight = np.ones_like(gain)
        out = light[..., ch]
        for i in range(orders):
            if i:
                weight *= gain
            for transmitted, rgb in lit[i]:
                if rgb[ch]:
                    out += weight * transmitted * rgb[ch]
    light[~_dilate(c.sigma > 0, 2)] = 0.0
    return light


def write_light_grid(
    combined: Path, lighting: Lighting, out: Path, metadata: dict[str, object] | None = None
) -> LightGrid:
    """Read the combined grids of ``combined``, compute their ``light`` grid under
    ``lighting`` and write all of them to ``out`` (atomically)."""
    start = time.perf_counter()
    vdb = openvdb()
    grids, _meta = vdb.readAll(str(combined))
    c = coarse_grids({g.name: g for g in grids}, lighting.clips)
    m, f, lo = c.matrix, c.factor, c.lo
    light = _light(c, lighting, m[:3, :3] * f)
    grid = vdb.Vec3SGrid()
    grid.name = LIGHT_GRID
    coarse = block_matrix(m, f, lo)
    grid.transform = vdb.createLinearTransform(coarse.T.tolist())  # OpenVDB uses row vectors
    grid.copyFromArray(np.ascontiguousarray(light), ijk=(0, 0, 0), tolerance=(0.0, 0.0, 0.0))
    for key, value in (metadata or {}).items():
        grid[key] = value
    write_grids(out, [*grids, grid])
    return LightGrid(out, f, tuple(int(n) for n in c.sigma.shape), time.perf_counter() - start)

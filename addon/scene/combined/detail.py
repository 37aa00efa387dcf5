"""How fine the combined volume needs to be: the render's pixel footprint on the atlas.

A render cannot show detail finer than its pixels. Where the atlas's voxels are much smaller
than a pixel at the nearest depth the atlas reaches (4,000 cells of 0.25 um in a 300 px
picture: about 3.5 voxels a pixel), the combined grids are built from blocks of voxels
(their means: :func:`....convert.grids.combine.combine_grids`), which integrate the same
extinction and emission with as many times fewer voxels as a block holds.

Along each index axis the block is the largest power of two of voxels (at most
:data:`MAX_FACTOR`) that spans at most :data:`BLOCK_PIXELS` of a pixel at the nearest depth
of the atlas's bounding sphere, where its voxels look largest: those cells' 0.25 x 0.25 x
0.5 um voxels become blocks of 2 x 2 x 1. The sphere, not the box, keeps the blocks the same
through a turntable around its centre. Where the camera is inside that sphere, or is not a
perspective or orthographic one, or the atlas has no converted folder, the blocks are single
voxels: the atlas's own. No grid is read here: the geometry comes from atlas.json.
"""

from __future__ import annotations

import functools
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from ....convert.manifest import MANIFEST_NAME, is_atlas_folder, read_manifest
from ..objects import atlas_folder, world_matrix

__all__ = ["BLOCK_PIXELS", "FULL", "MAX_FACTOR", "detail_factor", "pixel_footprint"]

#: The coarsest block: 2 voxels along an axis. Blocks are interpolated between their centres,
#: which blurs by about half a block: blocks of 4 and 8 voxels a pixel wide made small opaque
#: structures a pixel fatter and edges up to 50-100 levels darker (measured on the sample
#: upsampled 3x at 24 px); blocks of 2 within two thirds of a pixel changed 0.5 levels on
#: average (48 px) and the cells' picture by an RMSE of 3 (benchmarks/memory.py).
MAX_FACTOR = 2
#: The most of a pixel (at the nearest depth) a block may span.
BLOCK_PIXELS = 2 / 3
#: The atlas's own voxels.
FULL = (1, 1, 1)


@functools.lru_cache(maxsize=8)
def _field(folder: str, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """(index-to-mm matrix 4x4, the field's size in voxels) of the atlas in ``folder``."""
    manifest = read_manifest(Path(folder))
    return np.array(manifest.index_to_world, dtype=np.float64), np.array(manifest.dims, float)


def _atlas_geometry(root: Any) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(centre, radius, each index axis's voxel side), world units, of the atlas of ``root``
    (None: no converted folder to read them from, e.g. a scene built by hand)."""
    folder = atlas_folder(root)
    if not is_atlas_folder(folder):
        return None
    matrix, dims = _field(str(folder), (folder / MANIFEST_NAME).stat().st_mtime_ns)
    to_world = np.array(world_matrix(root), dtype=np.float64) @ matrix
    corners = np.array([[*c, 1.0] for c in itertools.product(*[(-0.5, n - 0.5) for n in dims])])
    world = (corners @ to_world.T)[:, :3]
    centre = world.mean(axis=0)
    radius = float(np.max(np.linalg.norm(world - centre, axis=1)))
    return centre, radius, np.linalg.norm(to_world[:3, :3], axis=0)


def _eye(camera: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(world matrix 4x4, position, unit view direction) of ``camera`` (it looks along -z)."""
    m = np.array(world_matrix(camera), dtype=np.float64)
    return m, m[:3, 3], -m[:3, 2] / np.linalg.norm(m[:3, 2])


def pixel_footprint(scene: Any, camera: Any, depth: float) -> float | None:
    """World units one pixel of ``scene``'s render spans at ``depth`` in front of ``camera``
    (None: a camera other than perspective or orthographic)."""
    data = camera.data
    if data.type not in ("PERSP", "ORTHO"):
        return None
    r = scene.render
    pixels = (r.resolution_x * r.resolution_percentage / 100.0,
              r.resolution_y * r.resolution_percentage / 100.0)  # fmt: skip
    m, position, forward = _eye(camera)
    frame = np.array([m @ np.array([*v, 1.0]) for v in data.view_frame(scene=scene)])[:, :3]
    # view_frame: top right, bottom right, bottom left, top left
    width = np.linalg.norm(frame[0] - frame[3]) / max(pixels[0], 1.0)
    height = np.linalg.norm(frame[0] - frame[1]) / max(pixels[1], 1.0)
    footprint = float(min(width, height))
    if data.type == "ORTHO":
        return footprint
    frame_depth = float(np.dot(frame.mean(axis=0) - position, forward))
    return footprint * depth / frame_depth


def detail_factor(scene: Any, root: Any) -> tuple[int, int, int]:
    """The blocks (voxels along each index axis, powers of two) the combined volume of the
    atlas of ``root`` can be built from for the next render of ``scene``: (1, 1, 1) is the
    atlas's own voxels."""
    camera = scene.camera
    geometry = None if camera is None else _atlas_geometry(root)
    if geometry is None:
        return FULL
    centre, radius, voxel = geometry
    _, position, forward = _eye(camera)
    nearest = float(np.dot(centre - position, forward)) - radius
    if camera.data.type == "PERSP" and nearest <= 0.0:
        return FULL
    footprint = pixel_footprint(scene, camera, nearest)
    if footprint is None:
        return FULL
    room = footprint * BLOCK_PIXELS
    return tuple(  # type: ignore[return-value]
        min(MAX_FACTOR, 2 ** math.floor(math.log2(room / side))) if room >= side else 1
        for side in voxel
    )

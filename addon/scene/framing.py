"""What a render shows, for framing it: the coarse cells of the visible structures (atlas.json's
``occupancy``), cut by the atlas's clip planes and box, in atlas mm; no grid is read.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...convert.grids.density import OCCUPANCY_CELLS
from ..plan.vtk_camera import VtkCamera, frame_points
from . import clip
from .objects import world_matrix
from .surfaces import structure_visible
from .volume_material import CLIPPED_PROP

__all__ = ["occupied_cells", "visible_camera", "visible_centres_mm", "visible_points_mm"]


def _clip_half_spaces(root: Any) -> tuple[list[tuple[np.ndarray, np.ndarray]], Any]:
    """The atlas's clip planes as half-spaces in atlas mm, and its clip box (lo, hi) that keeps
    its inside (an inverted box, which keeps the outside, does not narrow the view)."""
    to_atlas = np.linalg.inv(np.array(world_matrix(root), dtype=float))
    planes, box = [], None
    for obj in clip.clip_objects(root):
        m = to_atlas @ np.array(world_matrix(obj), dtype=float)
        invert = bool(obj.get(clip.CLIP_INVERT_PROP, False))
        if obj[clip.CLIP_KIND_PROP] == "plane":
            normal = m[:3, 2] / np.linalg.norm(m[:3, 2])
            planes.append((m[:3, 3], -normal if invert else normal))
        elif not invert:
            unit = ((np.arange(8)[:, None] >> np.arange(3)) & 1) * 2.0 - 1.0  # the cube's corners
            corners = unit @ m[:3, :3].T + m[:3, 3]
            box = (corners.min(axis=0), corners.max(axis=0))
    return planes, box


def occupied_cells(lo: Any, hi: Any, occupancy: str | None) -> tuple[np.ndarray, np.ndarray]:
    """The world boxes (lows, highs: (K, 3) each) of a structure's occupied coarse cells
    (atlas.json ``occupancy``), or its whole box where the folder has no occupancy."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not occupancy:
        return lo[None], hi[None]
    n = OCCUPANCY_CELLS
    bits = np.unpackbits(np.frombuffer(bytes.fromhex(occupancy), dtype=np.uint8))[: n**3]
    flat = np.nonzero(bits)[0]
    cells = np.stack([flat % n, flat // n % n, flat // (n * n)], axis=1)
    size = (hi - lo) / n
    return lo + cells * size, lo + (cells + 1) * size


#: Corner k of a cell takes the cell's high end on axis a where bit a of k is set; the 12 edges.
_CORNER_BITS = (np.arange(8)[:, None] >> np.arange(3)) & 1
_EDGES = np.array([(k, k | 1 << a) for k in range(8) for a in range(3) if not k >> a & 1])


def _kept_points(lows: np.ndarray, highs: np.ndarray, planes: list, box: Any) -> np.ndarray:
    """The points of the cells that the clip box and planes keep: the corners on the kept side
    of every plane, and where a plane cuts a cell, the points where it crosses the cell's
    edges (so a cut face is framed where it is)."""
    if box is not None:
        lows, highs = np.maximum(lows, box[0]), np.minimum(highs, box[1])
        inside = np.all(lows <= highs, axis=1)
        lows, highs = lows[inside], highs[inside]
    corners = np.where(_CORNER_BITS[None], highs[:, None], lows[:, None])  # (K, 8, 3)
    points = [corners.reshape(-1, 3)]
    for origin, normal in planes:
        side = (corners - origin) @ normal  # (K, 8)
        sa, sb = side[:, _EDGES[:, 0]], side[:, _EDGES[:, 1]]  # (K, 12)
        cut = (sa < 0.0) != (sb < 0.0)
        a, b = corners[:, _EDGES[:, 0]][cut], corners[:, _EDGES[:, 1]][cut]
        t = (sa[cut] / (sa[cut] - sb[cut]))[:, None]
        points.append(a + (b - a) * t)
    every = np.concatenate(points)
    keep = np.ones(len(every), dtype=bool)
    for origin, normal in planes:
        keep &= (every - origin) @ normal >= -1e-9
    return every[keep]


def visible_points_mm(atlas: Any) -> np.ndarray | None:
    """Points (N, 3) in atlas mm whose bounding volume is what the render shows: the corners of
    each visible structure's occupied cells (its box, for folders without ``occupancy``), cut
    by the clip planes and box where it is clipped; None where nothing is visible (or
    everything is cut away)."""
    planes, box = _clip_half_spaces(atlas.root)
    chosen = []
    for s in atlas.manifest.structures:
        obj = atlas.structures.get(s.label)
        if obj is None or not structure_visible(obj):
            continue
        lows, highs = occupied_cells(*s.bbox_world, getattr(s, "occupancy", None))
        if float(obj.get(CLIPPED_PROP, 1.0)) > 0.5:
            points = _kept_points(lows, highs, planes, box)
        else:
            points = _kept_points(lows, highs, [], None)
        if len(points):  # neighbouring cells share corners: each once (4,000 cells: 8x less)
            chosen.append(np.unique(points, axis=0))
    return np.concatenate(chosen) if chosen else None


def visible_camera(
    atlas: Any, towards_camera: Any, view_up: Any, view_angle_deg: float, aspect: float
) -> VtkCamera | None:
    """A camera framing what the render shows (:func:`visible_points_mm`), or None where
    nothing is visible."""
    points = visible_points_mm(atlas)
    if points is None:
        return None
    return frame_points(points, towards_camera, view_up, view_angle_deg, aspect, margin=1.1)


def visible_centres_mm(atlas: Any, labels: Any) -> dict[int, np.ndarray]:
    """The centre (atlas mm) of what the render shows of each structure of ``labels``: the
    mean of its occupied cells' centres that the clips keep (where it is clipped); left out
    where it is hidden or cut away whole."""
    planes, box = _clip_half_spaces(atlas.root)
    wanted = set(labels)
    out = {}
    for s in atlas.manifest.structures:
        obj = atlas.structures.get(s.label)
        if s.label not in wanted or obj is None or not structure_visible(obj):
            continue
        lows, highs = occupied_cells(*s.bbox_world, getattr(s, "occupancy", None))
        centres = (lows + highs) / 2.0
        if float(obj.get(CLIPPED_PROP, 1.0)) > 0.5:
            keep = np.ones(len(centres), dtype=bool)
            for origin, normal in planes:
                keep &= (centres - origin) @ normal >= 0.0
            if box is not None:
                keep &= np.all((centres >= box[0]) & (centres <= box[1]), axis=1)
            centres = centres[keep]
        if len(centres):
            out[s.label] = centres.mean(axis=0)
    return out

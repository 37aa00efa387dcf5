"""Each structure's grids, made the same way by a 3D conversion and by every time point of a
series: its smoothed density (and level set) computed in worker threads, its OpenVDB grids made
on the calling thread.

Cropping and smoothing (numpy, which releases the GIL) run in :data:`WORKERS` threads, in the
order the structures come; OpenVDB objects are made and freed on the calling thread only (its
bindings crash at exit when a grid crosses threads). A bounded window keeps few blocks in
memory at once.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .density import DensityBlock, LabelVoxels, density_block, density_grid
from .levelset import LevelSetBlock, level_set_block, level_set_grid

__all__ = ["WORKERS", "smoothed_in_order", "structure_grids"]

WORKERS = max(1, min(2, os.cpu_count() or 1))  # threads for numpy work (it releases the GIL)


def _blocks(
    g: LabelVoxels, dims: tuple[int, int, int], smooth: float, level_set: bool, m: np.ndarray
) -> tuple[DensityBlock, LevelSetBlock | None]:
    """A structure's smoothed density and, where asked for, its level set (worker threads)."""
    surface = level_set_block(g, dims, m) if level_set else None
    return density_block(g, dims, smooth, m), surface


def smoothed_in_order(
    stream: Iterable[LabelVoxels],
    dims: tuple[int, int, int],
    m: np.ndarray,
    smooth: float,
    level_set: bool,
) -> Iterator[tuple[LabelVoxels, DensityBlock, LevelSetBlock | None]]:
    """Each structure of ``stream`` with its smoothed density block and (``level_set``) its
    level set block, in the stream's order, at most ``2 * WORKERS + 1`` in flight."""
    pending: deque = deque()
    with ThreadPoolExecutor(WORKERS) as pool:
        for g in stream:
            pending.append((g, pool.submit(_blocks, g, dims, smooth, level_set, m)))
            if len(pending) > 2 * WORKERS:
                g, future = pending.popleft()
                yield (g, *future.result())
        while pending:
            g, future = pending.popleft()
            yield (g, *future.result())


def structure_grids(
    block: DensityBlock, surface: LevelSetBlock | None, m: np.ndarray, meta: dict, half: bool
) -> list:
    """The structure's OpenVDB grids: its density, then its level set where there is one."""
    grids = [density_grid(block, m, meta, half=half)]
    if surface is not None:
        grids.append(level_set_grid(surface, m, meta, half=half))
    return grids

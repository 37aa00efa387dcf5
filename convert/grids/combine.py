"""Many structures' density grids summed into one combined volume: extinction and emission.

With per-structure extinction sigma_i (per mm), density d_i (0..1) and colour c_i, the
structures' emission-absorption adds up voxel by voxel::

    extinction = sum_i sigma_i d_i            (per mm)
    emission   = sum_i sigma_i d_i c_i        (per mm, RGB)

and the colour a point shows is emission / extinction (the extinction-weighted mean colour;
the scattering albedo under lit shading). Both sums are linear in the d_i, so linearly
interpolating the combined grids gives exactly the sum of the linearly interpolated
structures: a renderer marching the combined volume integrates the same emission and
absorption as one marching every structure's own volume.

Structures exempt from clipping go into a second pair of grids (``extinction_exempt``,
``emission_exempt``) so a clip mask m can cut the rest: ``extinction * m + extinction_exempt``.

Memory is bounded: the structures' sparse grids are read once, then the union of their boxes
is summed in slabs of a few voxels along i (dense only within the slab, only over the boxes
that cross it) and each slab is handed to OpenVDB with zero tolerance, so the result is as
sparse as the union of the structures. No bpy here.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..manifest import GRID_NAME
from ..vdb import openvdb
from .blocks import Blocks, block_matrix, block_mean, block_sizes

__all__ = [
    "EMISSION_EXEMPT_GRID",
    "EMISSION_GRID",
    "EXTINCTION_EXEMPT_GRID",
    "EXTINCTION_GRID",
    "CombinedGrids",
    "Part",
    "channel_grids",
    "combine_grids",
    "combined_file",
    "combined_key",
    "index_matrix",
    "prune_combined",
    "write_grids",
]

EXTINCTION_GRID = "extinction"
EMISSION_GRID = "emission"
EXTINCTION_EXEMPT_GRID = "extinction_exempt"
EMISSION_EXEMPT_GRID = "emission_exempt"
#: The emission is three float grids, ``emission_r``, ``emission_g``, ``emission_b``: Cycles
#: holds a float grid sparse (NanoVDB) but took a Vec3 grid's whole box (measured on 4,000
#: cells: 2.1 GB for a Vec3 emission grid, 0.4 GB for each float one).
CHANNELS = ("r", "g", "b")


def channel_grids(emission: str) -> tuple[str, str, str]:
    """The three grids of emission grid ``emission`` (:data:`EMISSION_GRID` or the exempt)."""
    return tuple(f"{emission}_{c}" for c in CHANNELS)  # type: ignore[return-value]


#: Bump when what the grids hold changes: old combined files are then never reused.
FORMAT_VERSION = 2
#: Voxels along i summed at a time (a slab of the union box), at most; fewer where the slab's
#: sums would take more than :data:`SLAB_BYTES` (4 float channels, clipped and exempt).
SLAB_VOXELS = 32
SLAB_BYTES = 64 * 2**20
#: Where combined files live, in the render cache (:func:`..cache.cache_root`), and how many
#: are kept there (the most recently used): each is a look of an atlas (the seed: 64 MB).
COMBINED_DIR = "combined"
KEEP_FILES = 8


@dataclass(frozen=True)
class Part:
    """One structure's share of the combined volume."""

    #: Its density grid file (a FloatGrid named :data:`..manifest.GRID_NAME`).
    file: Path
    #: sigma per mm (0: contributes nothing and is skipped).
    extinction: float
    #: The colour it emits (or scatters): scene-linear, or display values, as the caller blends.
    color: tuple[float, float, float]
    #: False: exempt from clipping (goes into the ``*_exempt`` grids).
    clipped: bool = True


@dataclass(frozen=True)
class CombinedGrids:
    """What :func:`combine_grids` wrote."""

    path: Path
    parts: int
    active_voxels: int
    seconds: float
    file_bytes: int
    #: The largest dense buffers held at once (the slab sums and one structure's block).
    buffer_bytes: int


def combined_key(parts: Sequence[Part], side: str = "", factor: Blocks = 1) -> str:
    """A hash of everything the combined grids depend on: each part's grid file (path, size,
    modification time), extinction, colour and clipping, and :data:`FORMAT_VERSION`; then the
    hemisphere kept (``-left``) and the blocks (``-2x2x1``) where there are any."""
    rows = []
    for p in sorted(parts, key=lambda p: str(p.file)):
        st = Path(p.file).stat()
        color = [repr(float(c)) for c in p.color]
        file = str(Path(p.file).resolve())
        rows.append(
            [file, st.st_size, st.st_mtime_ns, repr(float(p.extinction)), color, bool(p.clipped)]
        )
    text = json.dumps([FORMAT_VERSION, rows], separators=(",", ":"))
    key = hashlib.sha1(text.encode("utf-8")).hexdigest()[:20] + (f"-{side}" if side else "")
    sizes = block_sizes(factor)
    return key + ("-" + "x".join(map(str, sizes)) if max(sizes) > 1 else "")


@dataclass
class _Loaded:
    part: Part
    #: The grid's own index of the first grid's index 0 (grids may be placed by their
    #: transforms' translations, whole voxels apart).
    shift: np.ndarray
    lo: np.ndarray  # active box, in the first grid's index space
    hi: np.ndarray  # inclusive
    grid_name: str = GRID_NAME
    #: The grid while the slabs it crosses are summed (read on first use, then let go: a
    #: grid's tree costs about 350 KB however small it is, 1.4 GB for 4,000 cells).
    grid: object | None = None

    def tree(self) -> object:
        """The grid, read from its file where not read yet."""
        if self.grid is None:
            self.grid = openvdb().read(str(self.part.file), self.grid_name)
        return self.grid


def _load(parts: Sequence[Part], grid_name: str) -> list[_Loaded]:
    """Every part with some extinction and active voxels, with its active box (from the
    file's metadata: the grids are read later, a slab at a time); all grids must share one
    voxel lattice (the same axes, origins whole voxels apart)."""
    vdb = openvdb()
    loaded: list[_Loaded] = []
    reference = None
    for part in parts:
        if not part.extinction > 0.0:
            continue
        grid = vdb.readGridMetadata(str(part.file), grid_name)
        try:
            count = int(grid["file_voxel_count"])  # type: ignore[index]
            lo, hi = grid["file_bbox_min"], grid["file_bbox_max"]  # type: ignore[index]
        except KeyError:  # written without its statistics: read it to know
            tree = vdb.read(str(part.file), grid_name)
            count = int(tree.activeVoxelCount())
            lo, hi = tree.evalActiveVoxelBoundingBox()
        if count == 0:
            continue
        frame = _frame(grid)
        if reference is None:
            reference = frame
        shift = _lattice_shift(reference, frame)
        if shift is None:
            raise ValueError(
                f"{part.file}: its grid's transform differs from the other structures'"
            )
        loaded.append(_Loaded(part, shift, np.array(lo) - shift, np.array(hi) - shift, grid_name))
    return loaded


def _frame(grid: object) -> np.ndarray:
    """World positions of index (0,0,0) and the three unit index steps: the grid's frame."""
    t = grid.transform  # type: ignore[attr-defined]
    return np.array([t.indexToWorld(p) for p in ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1))])


def index_matrix(grid: object) -> np.ndarray:
    """The grid's index-to-world (mm) transform as a 4x4 matrix of column vectors."""
    o, x, y, z = _frame(grid)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x - o, y - o, z - o, o
    return m


def _lattice_shift(reference: np.ndarray, frame: np.ndarray) -> np.ndarray | None:
    """The whole-voxel index offset from a grid of ``frame`` to the ``reference`` grid's
    index space (own index = reference index + shift), or None where their lattices differ."""
    axes_ref, axes = reference[1:] - reference[0], frame[1:] - frame[0]
    if not np.allclose(axes, axes_ref, rtol=1e-9, atol=1e-9):
        return None
    offset = np.linalg.solve(axes_ref.T, reference[0] - frame[0])  # own index of ref's 0
    shift = np.rint(offset)
    if not np.allclose(offset, shift, atol=1e-6):
        return None
    return shift.astype(np.int64)


class _Slab:
    """The dense sums of one slab, clipped and exempt: channel 0 extinction, 1-3 emission,
    each a plane (i, j, k) (numpy adds planes far faster than interleaved RGB)."""

    def __init__(self, shape: tuple[int, int, int], exempt: bool) -> None:
        self.sums = {
            False: np.zeros((4, *shape), np.float32),
            True: np.zeros((4, *shape), np.float32) if exempt else None,
        }

    def add(self, part: Part, at: tuple[slice, ...], block: np.ndarray) -> None:
        """Add a part's densities ``block`` (scaled in place) into the slab at ``at``."""
        sums = self.sums[not part.clipped]
        assert sums is not None
        np.multiply(block, np.float32(part.extinction), out=block)  # sigma d
        view = sums[0][at]
        view += block
        tmp = np.empty_like(block)
        for channel, c in enumerate(part.color, start=1):
            if c:
                view = sums[channel][at]
                view += np.multiply(block, np.float32(c), out=tmp)

    @property
    def nbytes(self) -> int:
        return sum(s.nbytes for s in self.sums.values() if s is not None)


def _keep_only(slab: _Slab, mask: np.ndarray) -> None:
    """Zero the slab's sums where ``mask`` (its shape) is False."""
    for sums in slab.sums.values():
        if sums is not None:
            sums *= mask[None].astype(np.float32)


def _new_grids(exempt: bool, transform: object) -> dict[str, object]:
    vdb = openvdb()
    names = [EXTINCTION_GRID, *channel_grids(EMISSION_GRID)]
    if exempt:
        names += [EXTINCTION_EXEMPT_GRID, *channel_grids(EMISSION_EXEMPT_GRID)]
    grids: dict[str, object] = {}
    for name in names:
        grid = vdb.FloatGrid()
        grid.name = name
        grid.transform = transform
        if "extinction" in name:
            grid.gridClass = vdb.GridClass.FOG_VOLUME
        grids[name] = grid
    return grids


def _store(grids: dict[str, object], slab: _Slab, ijk: tuple[int, int, int], f: Blocks) -> None:
    """Hand one slab's sums, averaged in blocks of ``f`` voxels, to the output grids at (fine)
    index ``ijk``, whole blocks from index 0 (zeros stay inactive)."""
    at = tuple(v // n for v, n in zip(ijk, block_sizes(f), strict=True))
    for exempt, sums in slab.sums.items():
        if sums is None:
            continue
        suffix = "_exempt" if exempt else ""
        names = [EXTINCTION_GRID + suffix, *channel_grids(EMISSION_GRID + suffix)]
        for name, plane in zip(names, sums, strict=True):
            coarse = np.ascontiguousarray(block_mean(plane, f))
            grids[name].copyFromArray(coarse, ijk=at, tolerance=0.0)  # type: ignore[attr-defined]


def combine_grids(
    parts: Sequence[Part],
    path: str | os.PathLike[str],
    *,
    slab_voxels: int = SLAB_VOXELS,
    grid_name: str = GRID_NAME,
    metadata: dict[str, object] | None = None,
    keep: Callable[[tuple[int, int, int], tuple[int, int, int]], np.ndarray] | None = None,
    factor: Blocks = 1,
) -> CombinedGrids:
    """Sum ``parts`` into the combined grids and write them to ``path`` (atomically).

    Writes ``extinction`` and ``emission_r/g/b`` (FloatGrids, per mm) of the
    clipped parts, and where some part is exempt from clipping ``extinction_exempt`` and
    ``emission_exempt`` of those; grids share the parts' transform. Parts without extinction
    or active voxels are skipped. Raises ValueError where the parts' transforms differ.
    ``keep(ijk, shape)`` (one hemisphere, :mod:`.hemispheres`) says which voxels of a box of
    the lattice stay: the others are left out of every grid. ``factor`` (one block size or
    one per index axis) over 1: the grids hold the means of blocks of that many voxels
    (:func:`block_matrix` places them): they integrate the same extinction and emission with
    as many times fewer voxels as a block holds.
    """
    start = time.perf_counter()
    path = Path(path)
    loaded = _load(parts, grid_name)
    exempt = any(not item.part.clipped for item in loaded)
    f = np.array(block_sizes(factor))
    first = openvdb().readGridMetadata(str(loaded[0].part.file), grid_name) if loaded else None
    if first is None:
        transform = openvdb().createLinearTransform()
    elif f.prod() > 1:
        coarse = block_matrix(index_matrix(first), factor)
        transform = openvdb().createLinearTransform(coarse.T.tolist())
    else:
        transform = first.transform  # type: ignore[attr-defined]
    grids = _new_grids(exempt, transform)
    buffer_bytes = 0
    if loaded:
        lo = np.min([item.lo for item in loaded], axis=0) // f * f  # whole blocks
        hi = (np.max([item.hi for item in loaded], axis=0) // f + 1) * f - 1
        plane = 16 * int(hi[1] - lo[1] + 1) * int(hi[2] - lo[2] + 1) * (2 if exempt else 1)
        step = max(1, min(int(slab_voxels), SLAB_BYTES // plane) // int(f[0])) * int(f[0])
        for a in range(int(lo[0]), int(hi[0]) + 1, step):
            b = min(a + step, int(hi[0]) + 1)  # the slab: i in [a, b)
            slab = _Slab((b - a, int(hi[1] - lo[1]) + 1, int(hi[2] - lo[2]) + 1), exempt)
            biggest = 0
            for item in loaded:
                i0, i1 = max(a, int(item.lo[0])), min(b - 1, int(item.hi[0]))
                if i0 > i1:
                    continue
                j0, k0 = int(item.lo[1]), int(item.lo[2])
                shape = (i1 - i0 + 1, int(item.hi[1]) - j0 + 1, int(item.hi[2]) - k0 + 1)
                block = np.zeros(shape, np.float32)
                own = (i0 + int(item.shift[0]), j0 + int(item.shift[1]), k0 + int(item.shift[2]))
                item.tree().copyToArray(block, ijk=own)  # type: ignore[attr-defined]
                at = (slice(i0 - a, i1 - a + 1), slice(j0 - int(lo[1]), j0 - int(lo[1]) + shape[1]),
                      slice(k0 - int(lo[2]), k0 - int(lo[2]) + shape[2]))  # fmt: skip
                slab.add(item.part, at, block)
                biggest = max(biggest, 2 * block.nbytes)
            buffer_bytes = max(buffer_bytes, slab.nbytes + biggest)
            if keep is not None:
                _keep_only(slab, keep((a, int(lo[1]), int(lo[2])), slab.sums[False].shape[1:]))
            _store(grids, slab, (a, int(lo[1]), int(lo[2])), factor)
            for item in loaded:
                if item.hi[0] < b:  # summed in full: its tree goes
                    item.grid = None
    for grid in grids.values():
        for key, value in (metadata or {}).items():
            grid[key] = value  # type: ignore[index]
    write_grids(path, list(grids.values()))
    active = sum(int(g.activeVoxelCount()) for g in grids.values())  # type: ignore[attr-defined]
    return CombinedGrids(path, len(loaded), active, time.perf_counter() - start,
                         path.stat().st_size, buffer_bytes)  # fmt: skip


def write_grids(path: Path, grids: list[object]) -> None:
    """Write ``grids`` to a temporary sibling of ``path``, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".partial.vdb", dir=path.parent)
    os.close(fd)
    try:
        openvdb().write(tmp, grids=grids)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def combined_file(key: str, root: str | os.PathLike[str]) -> Path:
    """The combined file of ``key`` under the cache folder ``root`` (the render cache:
    :func:`..cache.cache_root`, which the caller passes: grids sit below the cache)."""
    return Path(root) / COMBINED_DIR / f"{key}.vdb"


def prune_combined(keep: Path, max_files: int = KEEP_FILES) -> list[Path]:
    """Mark ``keep`` as just used and remove the least recently used combined files beside it
    beyond ``max_files`` (never ``keep``); returns those removed."""
    keep = Path(keep)
    if keep.is_file():
        os.utime(keep)
    files = sorted(keep.parent.glob("*.vdb"), key=_last_use, reverse=True)
    removed = []
    for path in [p for p in files if p != keep][max(0, max_files - 1) :]:
        try:
            path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def _last_use(path: Path) -> float:
    """A file's modification time (0 where another process removed it meanwhile)."""
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0

"""Surface meshes of label fields read chunk by chunk (OME-Zarr label images, BrainGlobe
version 3 atlases): the same closed, welded, placed and sized surfaces as in-memory fields give,
through ``mesh``, ``convert --meshes``, ``render --look surface`` and the add-on's surfaces.

The truth is independent of the readers: each structure's voxels at known array indices, and
their world positions from the formulas the formats define (OME-Zarr: ``scale * index +
translation``, along the anatomical directions where the axes give them; BrainGlobe ``asr``:
the left-posterior-inferior corner voxel at 0, x right, y anterior, z superior).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.grids.chunked import ChunkedLabels
from label_volumes.convert.mesh.extract import extract_meshes
from label_volumes.convert.readers import read_label_field

from zarr_fixtures import (
    BG_AXES,
    RESOLUTION_UM,
    multiscales,
    write_brainglobe_v3,
    write_ome_zarr2,
    write_ome_zarr3,
)

CHUNKS = (8, 8, 8)
#: OME-Zarr level 0: (z, y, x) voxels of 2 x 1 x 0.5 um, offset by (100, 50, 10) um.
SCALE0, SHIFT0 = np.array([2.0, 1.0, 0.5]), np.array([100.0, 50.0, 10.0])
BIG = 4_000_000_000  # beyond int32: VTK is given int64


def _ellipsoid(shape, centre, radii) -> np.ndarray:
    grid = np.indices(shape, dtype=float)
    return sum(((g - c) / r) ** 2 for g, c, r in zip(grid, centre, radii, strict=True)) <= 1.0


def cells_array() -> np.ndarray:
    """(z, y, x) = (20, 26, 34): two touching ellipsoids across chunk borders (1,000+ voxels
    each), a box on three faces of the field (open there), a 2 x 2 x 2 speck."""
    a = np.zeros((20, 26, 34), np.uint32)
    a[_ellipsoid(a.shape, (10, 12, 11), (6.5, 7.5, 8.5))] = 3
    a[_ellipsoid(a.shape, (10, 13, 24), (6.5, 7.5, 7.5))] = 7  # overwrites a rim of 3
    a[0:5, 0:6, 25:34] = BIG
    a[16:18, 20:22, 4:6] = 11
    return a


def bg_array() -> np.ndarray:
    """An asr annotation (22, 18, 26) of the fixture's ids: two touching ellipsoids, a box on
    the field's faces, a speck."""
    a = np.zeros((22, 18, 26), np.uint32)
    a[_ellipsoid(a.shape, (11, 9, 8), (7.5, 6.5, 7.5))] = 985
    a[_ellipsoid(a.shape, (11, 9, 18), (7.5, 6.5, 6.5))] = 385
    a[16:22, 0:4, 0:5] = 3_000_000_000
    a[2:4, 14:16, 20:22] = 1009
    return a


@dataclass
class Truth:
    """What a structure's surface must satisfy, from its voxels and their world centres."""

    count: int
    box: np.ndarray  # (2, 3) world mm of its voxel centres: min, max
    voxel_volume: float
    diagonal: float
    on_border: bool


def truths(array_zyx: np.ndarray, world_of, spacing_mm) -> dict[int, Truth]:
    """Each label's Truth; ``world_of`` maps array indices (N, 3) (z, y, x) to world mm."""
    out = {}
    shape = np.array(array_zyx.shape)
    for label in np.unique(array_zyx[array_zyx != 0]).tolist():
        index = np.argwhere(array_zyx == label)
        world = world_of(index)
        border = bool((index == 0).any() or (index == shape - 1).any())
        out[label] = Truth(len(index), np.array([world.min(0), world.max(0)]),
                           float(np.prod(spacing_mm)), float(np.linalg.norm(spacing_mm)),
                           border)  # fmt: skip
    return out


def _volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    v = vertices.astype(np.float64)
    t = triangles.astype(np.int64)
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6)


def check_surface(vertices, triangles, truth: Truth, field_box: np.ndarray, what) -> bool:
    """The in-memory surface checks on one structure's mesh; True where its volume was
    checked too (closed and 1,000 voxels or more)."""
    vertices = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    # welded: one vertex per position, so counting edges by vertex index finds every seam
    assert len(np.unique(vertices, axis=0)) == len(vertices), what
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    found, uses = np.unique(edges, axis=0, return_counts=True)
    assert set(np.unique(uses).tolist()) <= {1, 2, 4}, what
    open_ = found[uses == 1]
    assert truth.on_border or not len(open_), what  # closed, where it keeps off the border
    if len(open_):  # open only on the field's border: half a voxel beyond its voxel centres
        ends = vertices[open_.ravel()]
        margin = truth.diagonal / 2
        near = (np.abs(ends[:, None, :] - field_box[None, :, :]) <= margin).any(axis=(1, 2))
        assert near.all(), what
    lo, hi = truth.box[0] - truth.diagonal, truth.box[1] + truth.diagonal
    assert (vertices >= lo).all() and (vertices <= hi).all(), what
    if truth.on_border:
        return False
    volume = _volume(vertices, t)
    assert volume > 0, what  # outward
    if truth.count < 1000:
        return False
    assert abs(volume / (truth.count * truth.voxel_volume) - 1) <= 0.05, what
    return True


def check_meshes(meshes: dict, truth: dict[int, Truth]) -> None:
    """Every structure of ``truth`` (label -> mesh given) checked, two of them by volume."""
    assert sorted(meshes) == sorted(truth)
    boxes = np.array([[t.box[0] for t in truth.values()], [t.box[1] for t in truth.values()]])
    field_box = np.array([boxes[0].min(0), boxes[1].max(0)])
    checked = [
        check_surface(m.vertices, m.triangles, truth[label], field_box, label)
        for label, m in meshes.items()
    ]
    assert sum(checked) == 2


# --------------------------------------------------------------------------- fixtures

#: Mirrored anatomical axes (x runs right to left): the converter reverses index axis i.
MIRRORED_AXES = [
    {"name": n, "type": "space", "unit": "micrometer",
     "orientation": {"type": "anatomical", "value": v}}
    for n, v in (("z", "inferior-to-superior"), ("y", "posterior-to-anterior"),
                 ("x", "right-to-left"))
]  # fmt: skip
PLAIN_AXES = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]


@dataclass
class Source:
    """A chunked label field on disk, the array it holds per level and each level's truth."""

    path: Path
    levels: list[np.ndarray]
    truth: list[dict[int, Truth]]
    names: dict[int, str]
    mirrored: bool = False


def _omezarr(folder: Path, kind: str) -> Source:
    a = cells_array()
    levels = [a, a[::2, ::2, ::2].copy()]
    scales = [SCALE0, 2 * SCALE0]
    shifts = [SHIFT0, SHIFT0 + SCALE0 / 2]
    axes = MIRRORED_AXES if kind == "mirrored" else PLAIN_AXES
    ms = multiscales(axes, [s.tolist() for s in scales], [t.tolist() for t in shifts])
    write = write_ome_zarr2 if kind == "ngff04" else write_ome_zarr3
    path = write(folder / "image.ome.zarr" / "labels" / "cells", levels, ms, chunks=CHUNKS)
    sign = np.array([-1.0, 1.0, 1.0]) if kind == "mirrored" else np.ones(3)  # x, y, z

    def world(n: int):
        return lambda zyx: sign * (zyx * scales[n] + shifts[n])[:, ::-1] / 1000.0

    truth = [truths(lv, world(n), scales[n][::-1] / 1000) for n, lv in enumerate(levels)]
    names = {v: f"label_{v}" for v in (3, 7, 11, BIG)}
    return Source(path, levels, truth, names, mirrored=kind == "mirrored")


@pytest.fixture(params=["ngff04", "ngff05", "mirrored"])
def cells(request, tmp_path) -> Source:
    """An OME-Zarr label image with two levels, chunks of 8^3: Zarr format 2 (NGFF 0.4),
    format 3 (NGFF 0.5), and format 3 with mirrored anatomical axes."""
    return _omezarr(tmp_path, request.param)


def write_bg_v3(root: Path) -> Source:
    """The fixture's BrainGlobe version 3 atlas with a larger annotation (chunks of 8^3)."""
    atlas = write_brainglobe_v3(root)
    where = next(root.glob("annotation-sets/*/*/annotations_compressed.ome.zarr"))
    shutil.rmtree(where)
    a = bg_array()
    res = np.array(RESOLUTION_UM) / 1000.0  # mm per array axis
    ms = multiscales(BG_AXES, [res.tolist(), (2 * res).tolist()], [[0.0] * 3, (res / 2).tolist()])
    write_ome_zarr3(where, [a, a[::2, ::2, ::2].copy()], ms, chunks=CHUNKS)
    n = np.array(a.shape)

    def world(zyx):  # asr: axis 0 anterior->posterior (y), 1 superior->inferior (z), 2 x
        return np.stack([(n[2] - 1 - zyx[:, 2]) * res[2], (n[0] - 1 - zyx[:, 0]) * res[0],
                         (n[1] - 1 - zyx[:, 1]) * res[1]], axis=1)  # fmt: skip

    spacing = np.array([res[2], res[0], res[1]])
    names = {985: "Primary motor area", 385: "Primary visual area", 1009: "fiber tracts",
             3_000_000_000: "Beyond int32"}  # fmt: skip
    return Source(atlas, [a], [truths(a, world, spacing)], names)


@pytest.fixture
def brainglobe(tmp_path) -> Source:
    return write_bg_v3(tmp_path / "bg")


def by_label(meshes_by_name: dict, source: Source) -> dict:
    label_of = {name: label for label, name in source.names.items()}
    return {label_of[name]: mesh for name, mesh in meshes_by_name.items()}


# --------------------------------------------------------------------------- the meshes


@pytest.mark.parametrize("tile", [None, 1])  # a slab whole, or a chunk column at a time
def test_chunked_meshes_are_the_in_memory_meshes(cells, monkeypatch, tile):
    """The same field in memory and on disk: the same surfaces (triangle counts, vertices,
    volumes), smoothed or not, whether a slab is meshed whole or a chunk column at a time."""
    from label_volumes.convert.mesh import chunked

    if tile is not None:
        monkeypatch.setattr(chunked, "TILE_VOXELS", tile)
    field = read_label_field(cells.path, level=0)
    assert isinstance(field.labels, ChunkedLabels)
    dense = replace(field, labels=cells.levels[0].transpose(2, 1, 0))
    field, dense = field.right_handed(), dense.right_handed()
    assert field.reversed_axis == (0 if cells.mirrored else None)
    labels = sorted(cells.truth[0])
    tol = 1e-3 * float(np.min(field.spacing))
    for smoothing in (0, 25):
        ours = extract_meshes(field, labels, smoothing=smoothing)
        theirs = extract_meshes(dense, labels, smoothing=smoothing)
        assert sorted(ours) == sorted(theirs) == labels
        for label in labels:
            a, b = ours[label], theirs[label]
            assert a.triangle_count == b.triangle_count > 0, label
            np.testing.assert_allclose(np.sort(a.vertices, 0), np.sort(b.vertices, 0), atol=tol)
            va, vb = _volume(a.vertices, a.triangles), _volume(b.vertices, b.triangles)
            assert va == pytest.approx(vb, rel=1e-4), label
        if smoothing == 0:  # unsmoothed surface nets are exact: the voxel volume
            for label in labels:
                t = cells.truth[0][label]
                if not t.on_border:
                    got = _volume(ours[label].vertices, ours[label].triangles)
                    assert got == pytest.approx(t.count * t.voxel_volume, rel=1e-5)
    check_meshes(ours, cells.truth[0])  # the default smoothing


def test_noise_meshes_like_the_in_memory_field_vertex_for_vertex(tmp_path, monkeypatch):
    """Random voxels of three labels and background, chunks of 4^3, tiles of one chunk
    column: locally non-manifold cells, where surface nets make several coincident vertices
    (whose positions part when smoothed); each tile's cells decide alike, so every structure
    has the in-memory mesh's vertex and triangle counts, and smoothed the same vertices."""
    from label_volumes.convert.mesh import chunked

    monkeypatch.setattr(chunked, "TILE_VOXELS", 1)
    a = np.random.default_rng(7).integers(0, 4, (11, 13, 15)).astype(np.uint16)
    ms = multiscales(PLAIN_AXES, [[1.0, 1.0, 1.0]], [[0.0, 0.0, 0.0]])
    path = write_ome_zarr3(tmp_path / "noise.ome.zarr", [a], ms, chunks=(4, 4, 4))
    field = read_label_field(path).right_handed()
    dense = replace(field, labels=a.transpose(2, 1, 0))
    for smoothing in (0, 25):
        ours = extract_meshes(field, [1, 2, 3], smoothing=smoothing)
        theirs = extract_meshes(dense, [1, 2, 3], smoothing=smoothing)
        split = 0
        for label in (1, 2, 3):
            x, y = ours[label], theirs[label]
            assert (len(x.vertices), x.triangle_count) == (len(y.vertices), y.triangle_count)
            split += len(x.vertices) - len(np.unique(x.vertices, axis=0))
            np.testing.assert_allclose(np.sort(x.vertices, 0), np.sort(y.vertices, 0), atol=1e-4)
        if smoothing == 0:
            assert split > 10, split  # coincident vertices, as many as in memory


def test_the_array_is_read_once_a_chunk_at_a_time(tmp_path):
    """Bounded memory: every read is one chunk, each chunk read once."""
    source = _omezarr(tmp_path, "ngff05")
    field = read_label_field(source.path, level=0).right_handed()
    reads: list[int] = []

    class Recording:
        def __init__(self, array):
            self.array, self.shape, self.dtype = array, array.shape, array.dtype
            self.chunks = array.chunks

        def __getitem__(self, key):
            block = np.asarray(self.array[key])
            reads.append(block.size)
            return block

    labels = replace(field.labels, array=Recording(field.labels.array))
    meshes = extract_meshes(replace(field, labels=labels), sorted(source.truth[0]))
    check_meshes(meshes, source.truth[0])
    chunks = np.prod([-(-n // c) for n, c in zip(source.levels[0].shape, CHUNKS, strict=True)])
    assert len(reads) == chunks and max(reads) <= np.prod(CHUNKS)


# --------------------------------------------------------------------------- the commands

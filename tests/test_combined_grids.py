"""The combined volume's grids (convert/grids/combine.py): the structures' extinction and
emission summed voxel by voxel, read back through OpenVDB alone. No Blender scene.

Structures are small random density blocks (values 0..1, zeros outside), written as the
converter writes them; the expected sums are computed with numpy on the dense union box.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.grids.combine import (
    EMISSION_EXEMPT_GRID,
    EMISSION_GRID,
    EXTINCTION_EXEMPT_GRID,
    EXTINCTION_GRID,
    Part,
    channel_grids,
    combine_grids,
    combined_file,
    combined_key,
    prune_combined,
)
from label_volumes.convert.vdb import openvdb

#: A right-handed, anisotropic, rotated index-to-world matrix in OpenVDB's row-vector form.
MATRIX = [[0.8, 0.1, 0.0, 0.0], [-0.1, 0.8, 0.0, 0.0], [0.0, 0.0, 1.2, 0.0], [5.0, -3.0, 7.0, 1.0]]


def write_block(
    path: Path, values: np.ndarray, origin: tuple[int, int, int], matrix=MATRIX
) -> Path:
    """A FloatGrid "density" holding ``values`` from voxel ``origin`` (zeros inactive)."""
    vdb = openvdb()
    grid = vdb.FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(values, np.float32), ijk=origin, tolerance=0.0)
    grid.name = "density"
    grid.gridClass = vdb.GridClass.FOG_VOLUME
    grid.transform = vdb.createLinearTransform(matrix)
    vdb.write(str(path), grids=[grid])
    return path


def dense(grid, lo, shape) -> np.ndarray:
    """The grid's values on the box from ``lo`` of ``shape`` (3 dimensions); an emission
    grid's (a dict of its three channel grids, :func:`emission_of`): (*shape, 3)."""
    if isinstance(grid, dict):
        return np.stack([dense(g, lo, shape[:3]) for g in grid.values()], axis=-1)
    out = np.zeros(shape, np.float32)
    grid.copyToArray(out, ijk=tuple(lo))
    return out


def by_name(path) -> dict:
    """The file's grids by name, each emission's three channel grids as one dict entry."""
    grids = {g.name: g for g in openvdb().readAll(str(path))[0]}
    for emission in (EMISSION_GRID, EMISSION_EXEMPT_GRID):
        names = channel_grids(emission)
        if all(n in grids for n in names):
            grids[emission] = {n: grids.pop(n) for n in names}
    return grids


@pytest.fixture
def blocks(tmp_path):
    """Three overlapping random structures: (path, values, origin) each."""
    rng = np.random.default_rng(17)
    specs = [((20, 14, 9), (0, 0, 0)), ((11, 18, 12), (9, 5, 3)), ((6, 6, 6), (-4, 12, 7))]
    out = []
    for n, (shape, origin) in enumerate(specs):
        values = rng.random(shape).astype(np.float32)
        values[values < 0.3] = 0.0  # sparse, as the converter's grids are
        out.append((write_block(tmp_path / f"s{n}.vdb", values, origin), values, origin))
    return out


def expected(blocks, parts, lo, shape, exempt: bool):
    """numpy's extinction and emission sums on the box, of the (non-)exempt parts."""
    ext = np.zeros(shape, np.float64)
    emit = np.zeros((*shape, 3), np.float64)
    for (_, values, origin), part in zip(blocks, parts, strict=True):
        if part.clipped == exempt:
            continue
        at = tuple(
            slice(o - low, o - low + n) for o, low, n in zip(origin, lo, values.shape, strict=True)
        )
        ext[at] += part.extinction * values
        emit[at] += part.extinction * values[..., None] * np.asarray(part.color)
    return ext, emit


def test_grids_hold_the_extinction_and_emission_sums(blocks, tmp_path):
    parts = [
        Part(blocks[0][0], 0.288, (1.0, 0.2, 0.0)),
        Part(blocks[1][0], 1.5, (0.1, 0.9, 0.4)),
        Part(blocks[2][0], 0.7, (0.3, 0.3, 1.0), clipped=False),
    ]
    result = combine_grids(parts, tmp_path / "out" / "c.vdb", slab_voxels=4)
    assert result.parts == 3 and result.path.is_file() and result.file_bytes > 0
    names = {g.name for g in openvdb().readAll(str(result.path))[0]}
    assert names == {EXTINCTION_GRID, *channel_grids(EMISSION_GRID), EXTINCTION_EXEMPT_GRID,
                     *channel_grids(EMISSION_EXEMPT_GRID)}  # fmt: skip
    assert all(openvdb().read(str(result.path), n).valueTypeName == "float" for n in names)
    grids = by_name(result.path)
    lo, shape = (-4, 0, 0), (24, 24, 16)
    for exempt, (e_name, s_name) in (
        (False, (EXTINCTION_GRID, EMISSION_GRID)),
        (True, (EXTINCTION_EXEMPT_GRID, EMISSION_EXEMPT_GRID)),
    ):
        ext, emit = expected(blocks, parts, lo, shape, exempt)
        assert dense(grids[e_name], lo, shape) == pytest.approx(ext, abs=1e-5)
        assert dense(grids[s_name], lo, (*shape, 3)) == pytest.approx(emit, abs=1e-5)
        # sparse: exactly the voxels where some structure has density are active
        assert grids[e_name].activeVoxelCount() == int(np.count_nonzero(ext))
    # the structures' own frame: voxel (1, 2, 3) is where their grids put it
    frame = grids[EXTINCTION_GRID].transform.indexToWorld((1, 2, 3))
    ref = openvdb().read(str(blocks[0][0]), "density").transform.indexToWorld((1, 2, 3))
    assert frame == pytest.approx(ref)


def test_slab_size_changes_nothing_and_exempt_grids_only_when_needed(blocks, tmp_path):
    parts = [Part(p, 0.5 + n, (0.2 * n, 0.5, 1.0 - 0.3 * n)) for n, (p, _, _) in enumerate(blocks)]
    a = combine_grids(parts, tmp_path / "a.vdb", slab_voxels=1)
    b = combine_grids(parts, tmp_path / "b.vdb", slab_voxels=1000)
    ga, gb = by_name(a.path), by_name(b.path)
    assert set(ga) == set(gb) == {EXTINCTION_GRID, EMISSION_GRID}
    lo, shape = (-4, 0, 0), (24, 24, 16)
    for name, sh in ((EXTINCTION_GRID, shape), (EMISSION_GRID, (*shape, 3))):
        assert np.array_equal(dense(ga[name], lo, sh), dense(gb[name], lo, sh))
    assert a.active_voxels == b.active_voxels
    assert a.buffer_bytes < b.buffer_bytes  # the slab bounds the dense buffers


def test_transparent_and_empty_structures_are_skipped(blocks, tmp_path):
    empty = write_block(tmp_path / "empty.vdb", np.zeros((4, 4, 4)), (0, 0, 0))
    parts = [Part(blocks[0][0], 0.0, (1.0, 1.0, 1.0)), Part(empty, 1.0, (1.0, 0.0, 0.0)),
             Part(blocks[1][0], 0.4, (0.0, 1.0, 0.0))]  # fmt: skip
    result = combine_grids(parts, tmp_path / "c.vdb")
    assert result.parts == 1
    grid = openvdb().read(str(result.path), EXTINCTION_GRID)
    assert grid.activeVoxelCount() == int(np.count_nonzero(blocks[1][1]))
    nothing = combine_grids([parts[0]], tmp_path / "none.vdb")
    assert nothing.parts == 0 and nothing.active_voxels == 0  # written, renders as nothing


def test_structures_of_other_frames_are_refused(blocks, tmp_path):
    shifted = [row[:] for row in MATRIX]
    shifted[3] = [5.0, -3.0, 7.5, 1.0]
    other = write_block(tmp_path / "other.vdb", blocks[0][1], (0, 0, 0), shifted)
    parts = [Part(blocks[0][0], 1.0, (1, 1, 1)), Part(other, 1.0, (1, 1, 1))]
    with pytest.raises(ValueError, match=r"other\.vdb: its grid's transform differs"):
        combine_grids(parts, tmp_path / "c.vdb")
    assert not (tmp_path / "c.vdb").exists()


def test_grids_placed_whole_voxels_apart_share_one_lattice(blocks, tmp_path):
    """A grid whose transform moves it by whole voxels is the same grid with shifted indices."""
    moved = [row[:] for row in MATRIX]
    moved[3] = [5.0 + 3 * 0.8 - 2 * 0.1, -3.0 + 3 * 0.1 + 2 * 0.8, 7.0 - 1.2, 1.0]  # (3, 2, -1)
    values, origin = blocks[1][1], blocks[1][2]
    shifted = write_block(tmp_path / "moved.vdb", values, tuple(o - d for o, d in
                          zip(origin, (3, 2, -1), strict=True)), moved)  # fmt: skip
    parts = [Part(blocks[0][0], 1.0, (1.0, 0.0, 0.0)), Part(blocks[1][0], 2.0, (0.0, 1.0, 0.0))]
    same = [parts[0], Part(shifted, 2.0, (0.0, 1.0, 0.0))]
    a = combine_grids(parts, tmp_path / "a.vdb")
    b = combine_grids(same, tmp_path / "b.vdb")
    lo, shape = (-4, 0, 0), (24, 24, 16)
    for name, sh in ((EXTINCTION_GRID, shape), (EMISSION_GRID, (*shape, 3))):
        ga, gb = (by_name(r.path)[name] for r in (a, b))
        assert np.array_equal(dense(ga, lo, sh), dense(gb, lo, sh))


def test_key_follows_every_input_and_not_the_order(blocks):
    a, b = (Part(blocks[0][0], 0.3, (1.0, 0.5, 0.0)), Part(blocks[1][0], 0.6, (0.0, 0.5, 1.0)))
    key = combined_key([a, b])
    assert combined_key([b, a]) == key
    changed = [
        Part(a.file, 0.31, a.color),
        Part(a.file, a.extinction, (1.0, 0.5, 0.01)),
        Part(a.file, a.extinction, a.color, clipped=False),
        Part(blocks[2][0], a.extinction, a.color),
    ]
    keys = {combined_key([c, b]) for c in changed}
    assert key not in keys and len(keys) == len(changed)
    assert combined_key([a]) != key
    # one hemisphere and blocks of voxels: keys of their own, the atlas's voxels none
    assert combined_key([a, b], "left", (2, 2, 1)) == key + "-left-2x2x1"
    assert combined_key([a, b], factor=2) == key + "-2x2x2"
    assert combined_key([a, b], "", (1, 1, 1)) == key
    st = blocks[0][0].stat()
    os.utime(blocks[0][0], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the grid file changed
    assert combined_key([a, b]) != key


def test_files_live_in_the_cache_and_the_least_recent_go(tmp_path, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    from label_volumes.convert.cache import cache_root

    assert combined_file("abc", cache_root()) == tmp_path / "cache" / "combined" / "abc.vdb"
    folder = tmp_path / "cache" / "combined"
    folder.mkdir(parents=True)
    files = []
    for n in range(5):
        path = folder / f"{n}.vdb"
        path.write_bytes(b"x")
        os.utime(path, (1000 + n, 1000 + n))
        files.append(path)
    removed = prune_combined(files[0], max_files=3)  # the oldest, just used again: kept
    assert sorted(p.name for p in removed) == ["1.vdb", "2.vdb"]
    assert sorted(p.name for p in folder.iterdir()) == ["0.vdb", "3.vdb", "4.vdb"]


def test_blocks_hold_the_means_of_their_voxels_where_their_voxels_are(blocks, tmp_path):
    from label_volumes.convert.grids.blocks import block_mean

    parts = [
        Part(blocks[0][0], 0.288, (1.0, 0.2, 0.0)),
        Part(blocks[1][0], 1.5, (0.1, 0.9, 0.4)),
        Part(blocks[2][0], 0.7, (0.3, 0.3, 1.0), clipped=False),
    ]
    fine = combine_grids(parts, tmp_path / "fine.vdb")
    f = (2, 3, 1)  # any whole sizes, one per axis; slabs of 3 voxels become whole blocks
    coarse = combine_grids(parts, tmp_path / "coarse.vdb", factor=f, slab_voxels=3)
    gf, gc = by_name(fine.path), by_name(coarse.path)
    assert set(gf) == set(gc)
    lo, shape = (-4, 0, 0), (24, 24, 16)  # the union box, whole blocks from index 0
    clo, cshape = (-2, 0, 0), (12, 8, 16)
    for exempt, (e_name, s_name) in (
        (False, (EXTINCTION_GRID, EMISSION_GRID)),
        (True, (EXTINCTION_EXEMPT_GRID, EMISSION_EXEMPT_GRID)),
    ):
        ext, emit = expected(blocks, parts, lo, shape, exempt)
        want = block_mean(ext.astype(np.float32), f)
        got = dense(gc[e_name], clo, cshape)
        assert got == pytest.approx(want, abs=1e-5)
        assert dense(gc[s_name], clo, (*cshape, 3)) == pytest.approx(
            block_mean(emit.astype(np.float32), f), abs=1e-5
        )
        # the same extinction integrated: each block stands for 6 voxels
        assert got.sum() * 6 == pytest.approx(ext.sum(), rel=1e-5)
        assert gc[e_name].activeVoxelCount() == int(np.count_nonzero(want))
    assert coarse.active_voxels < fine.active_voxels / 3
    # a block sits at the mean of its voxels' places
    t_fine, t_coarse = gf[EXTINCTION_GRID].transform, gc[EXTINCTION_GRID].transform
    for ijk in ((0, 0, 0), (-2, 5, 11), (3, 1, 2)):
        mean = (2 * ijk[0] + 0.5, 3 * ijk[1] + 1.0, ijk[2])
        assert t_coarse.indexToWorld(ijk) == pytest.approx(t_fine.indexToWorld(mean), abs=1e-9)

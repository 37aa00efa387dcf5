"""The manifest of a series: its file names, every file listed, and each structure's union box
and coarse shape over time (:func:`..series.tracks.union_occupancy`): the shape of a still
structure unchanged, every time point's occupied cells covered for a moving one."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest

from label_volumes.convert.grids.density import OCCUPANCY_CELLS, occupancy_bits, world_bounds
from label_volumes.convert.manifest import Structure, read_manifest, time_point_file
from label_volumes.convert.pipeline import convert
from label_volumes.convert.series.tracks import union_occupancy

from fields import moving_cube

M = np.diag([0.5, 1.0, 2.0, 1.0])


def bits(hex_bits: str) -> np.ndarray:
    """The cells an occupancy sets, as a bool array [c, b, a]."""
    n = OCCUPANCY_CELLS
    flat = np.unpackbits(np.frombuffer(bytes.fromhex(hex_bits), np.uint8))[: n**3].astype(bool)
    return flat.reshape(n, n, n)


def shape_of(ijk: np.ndarray) -> tuple[list[list[float]], str]:
    """A structure's box and occupancy from its voxel indices (as a 3D conversion makes them)."""
    columns = tuple(ijk.T)
    box = world_bounds(columns, M)
    return box, occupancy_bits(columns, M, box)


def test_time_point_files():
    assert time_point_file("structures/3_cell_0000.vdb", 7) == "structures/3_cell_0007.vdb"
    assert time_point_file("structures/3_label_10_0000.vdb", 12) == "structures/3_label_10_0012.vdb"
    with pytest.raises(ValueError, match="not the first file"):
        time_point_file("structures/3_cell.vdb", 1)
    s = Structure(3, "cell", [1, 0, 0], "structures/3_cell_0000.vdb", 1, [[0] * 3] * 2)
    assert s.grid_files() == [("structures/3_cell_0000.vdb", None)]
    s.file_bytes_series = [10, 20]
    assert s.grid_files() == [
        ("structures/3_cell_0000.vdb", 10),
        ("structures/3_cell_0001.vdb", 20),
    ]


def test_the_union_of_one_shape_is_that_shape():
    rng = np.random.default_rng(0)
    ijk = rng.integers(0, 30, (200, 3))
    box, occupancy = shape_of(ijk)
    assert union_occupancy([box], [occupancy]) == (box, occupancy)
    assert union_occupancy([box] * 3, [occupancy] * 3) == (box, occupancy)  # a still structure


def test_the_union_of_a_moving_shape_covers_each_time_points_cells():
    """Every cell a time point's occupancy sets (a world box) lies in set cells of the union."""
    g = np.indices((7, 7, 7)).reshape(3, -1).T
    ball = g[((g - 3) ** 2).sum(1) <= 9]
    moves = [np.array([4 * t, 2 * t, 0]) for t in range(6)]
    shapes = [shape_of(ball + move) for move in moves]
    box, occupancy = union_occupancy([s[0] for s in shapes], [s[1] for s in shapes])
    every = np.concatenate([ball + move for move in moves])
    assert np.allclose(box, world_bounds(tuple(every.T), M))
    union, n = bits(occupancy), OCCUPANCY_CELLS
    lo, size = np.asarray(box[0]), np.asarray(box[1]) - np.asarray(box[0])
    for own_box, own in shapes:
        own_lo = np.asarray(own_box[0])
        own_size = np.maximum(np.asarray(own_box[1]) - own_lo, 1e-12)
        cba = np.argwhere(bits(own))
        centres = own_lo + (cba[:, ::-1] + 0.5) * own_size / n
        a, b, c = np.clip(np.floor((centres - lo) / size * n).astype(int), 0, n - 1).T
        assert union[c, b, a].all()
    assert 0 < union.sum() < n**3 / 2  # a track along the diagonal, not the whole box


def test_the_union_of_thin_and_single_voxel_shapes():
    single = [shape_of(np.array([[t, 0, 5]])) for t in range(4)]
    box, occupancy = union_occupancy([s[0] for s in single], [s[1] for s in single])
    assert box == [[0.0, 0.0, 10.0], [1.5, 0.0, 10.0]]
    cells = np.argwhere(bits(occupancy))
    assert sorted(cells[:, 2].tolist()) == [0, 2, 5, 7] and set(cells[:, 0]) == {0}


def test_a_series_manifest_reads_back(tmp_path):
    nib.save(nib.Nifti1Image(moving_cube(count=3), np.eye(4)), str(tmp_path / "m.nii.gz"))
    manifest = convert(tmp_path / "m.nii.gz", tmp_path / "out").manifest
    back = read_manifest(tmp_path / "out")
    assert back == manifest and back.time_points == [0.0, 1.0, 2.0]
    (s,) = back.structures
    assert [f for f, _ in s.grid_files()] == [f"structures/1_label_1_{t:04d}.vdb" for t in range(3)]
    assert [b for _, b in s.grid_files()] == s.file_bytes_series

"""The labels present in a field: every integer type, memory order and shape, against np.unique."""

from __future__ import annotations

import numpy as np
import pytest

from label_volumes.convert.labelfield import present_labels

DTYPES = [np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.int64, np.uint64]


def _expected(a: np.ndarray) -> list[int]:
    values = np.unique(a)
    return [int(v) for v in values if v != 0]


@pytest.mark.parametrize("dtype", DTYPES)
def test_runs_and_noise_of_every_type_give_the_values_np_unique_gives(dtype):
    rng = np.random.default_rng(3)
    info = np.iinfo(dtype)
    palette = rng.integers(max(info.min, -(2**40)), min(info.max, 2**40), 300).astype(dtype)
    palette[0] = 0
    # blocks of 6 voxels (runs along every axis) over a 90 x 60 x 50 field, then noise on top
    blocks = rng.integers(0, len(palette), (15, 10, 9))
    field = palette[np.kron(blocks, np.ones((6, 6, 6), np.int64))[:90, :60, :50]]
    field.reshape(-1)[rng.integers(0, field.size, 5000)] = palette[rng.integers(0, 300, 5000)]
    for view in (field, np.asfortranarray(field), field[::-1, :, ::2], field.transpose(2, 0, 1)):
        got = present_labels(view)
        assert [int(v) for v in got] == _expected(view)


def test_an_extreme_label_and_the_empty_cases():
    a = np.zeros((40, 40, 40), np.uint32)
    a[3:9, 5, 7] = 4_294_967_295  # the largest uint32 label, as an Allen-style atlas may use
    a[20, 20, 20] = 614_454_277
    assert [int(v) for v in present_labels(a)] == [614_454_277, 4_294_967_295]
    assert present_labels(np.zeros((5, 5, 5), np.int32)).size == 0
    assert present_labels(np.zeros((0, 4, 4), np.uint16)).size == 0
    assert present_labels(np.zeros((0, 4, 4), np.int64)).size == 0


@pytest.mark.parametrize("dtype", [np.uint16, np.int32, np.uint64])
def test_runs_across_the_chunks_two_threads_share(dtype):
    """Over 3 chunks of 2**22 voxels, with runs that cross the chunk borders and values that
    occur only there."""
    step = 1 << 22
    a = np.zeros(3 * step + 5, dtype)
    big = 2**50 + 3 if dtype == np.uint64 else np.iinfo(dtype).max
    a[step - 2 : step + 3] = 11  # a run across the first border
    a[2 * step - 1] = big  # the last voxel of the second chunk
    a[2 * step] = 12  # the first voxel of the third
    a[-1] = 13
    assert [int(v) for v in present_labels(a.reshape(1, 1, -1))] == sorted([11, 12, 13, int(big)])


def test_half_floats_are_not_read_as_16_bit_integers():
    a = np.array([0.0, 0.5, 1.5, 1.5], np.float16)
    assert present_labels(a).tolist() == [0.5, 1.5]

"""MetaImage (.mha, .mhd) against SimpleITK: geometry, labels and their types, and the
seed atlas read in full.

The synthetic volume (helpers.py) has distinct voxel values, anisotropic spacing, a non-zero
origin and a rotated + axis-permuted + flipped direction, so any transposed matrix, reversed
axis or misplaced origin shows up as a wrong world position or a wrong label at a known voxel.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from reader_volume import DIRECTION, ORIGIN, SPACING
from reader_volume import assert_matches_sitk as _assert_matches_sitk
from reader_volume import volume_labels as _labels
from reader_volume import volume_sitk_image as _sitk_image

from label_volumes.convert.readers import read_label_field

sitk = pytest.importorskip("SimpleITK")


@pytest.mark.parametrize(
    ("name", "compress"),
    [("labels.mha", True), ("labels.mha", False), ("labels.mhd", False), ("labels.mhd", True)],
)
def test_metaimage_matches_simpleitk(tmp_path: Path, name: str, compress: bool) -> None:
    path = tmp_path / name
    sitk.WriteImage(_sitk_image(_labels()), str(path), useCompression=compress)
    if name.endswith(".mhd"):
        assert any(p.suffix in (".raw", ".zraw") for p in tmp_path.iterdir())
    _assert_matches_sitk(path)
    lf = read_label_field(path)
    assert lf.space == "LPS"
    assert lf.labels.dtype == np.int16
    np.testing.assert_array_equal(lf.labels, _labels())
    np.testing.assert_allclose(lf.spacing, SPACING)
    np.testing.assert_allclose(lf.origin, ORIGIN)
    np.testing.assert_allclose(lf.direction, DIRECTION, atol=1e-9)
    assert lf.source == path


def test_metaimage_transform_matrix_is_column_major(tmp_path: Path) -> None:
    """ITK writes the direction of index axis 0 first: VTK's reader reads it transposed."""
    path = tmp_path / "labels.mha"
    sitk.WriteImage(_sitk_image(_labels()), str(path))
    header = path.read_bytes()[:600].decode("latin-1")
    line = next(x for x in header.splitlines() if x.startswith("TransformMatrix"))
    numbers = np.array([float(v) for v in line.split("=")[1].split()])
    np.testing.assert_allclose(numbers.reshape(3, 3).T, DIRECTION, atol=1e-12)
    np.testing.assert_allclose(read_label_field(path).direction, DIRECTION, atol=1e-9)


def test_metaimage_labels_are_a_zero_copy_view(tmp_path: Path) -> None:
    path = tmp_path / "labels.mha"
    sitk.WriteImage(_sitk_image(_labels()), str(path))
    lf = read_label_field(path)
    assert lf.labels.flags.f_contiguous
    assert lf.labels.base is not None
    assert lf.labels.flags.writeable


def test_metaimage_without_orientation_code_is_unknown_space(tmp_path: Path) -> None:
    path = tmp_path / "labels.mha"
    raw = _labels().tobytes(order="F")
    header = (
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
        "TransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = 1 2 3\nElementSpacing = 1 1 2\n"
        "DimSize = 7 5 4\nAnatomicalOrientation = ???\nElementType = MET_SHORT\n"
        "ElementDataFile = LOCAL\n"
    )
    path.write_bytes(header.encode() + raw)
    lf = read_label_field(path)
    assert lf.space == "unknown"
    assert lf.origin == (1.0, 2.0, 3.0)
    assert lf.spacing == (1.0, 1.0, 2.0)
    np.testing.assert_array_equal(lf.labels, _labels())


def test_float_file_with_integer_values_is_cast(tmp_path: Path) -> None:
    path = tmp_path / "float.mha"
    a = _labels(np.float32)
    sitk.WriteImage(_sitk_image(a), str(path))
    lf = read_label_field(path)
    assert lf.labels.dtype == np.uint8  # 1..140 fits
    np.testing.assert_array_equal(lf.labels, a.astype(np.uint8))
    b = a.astype(np.float64) - 500
    sitk.WriteImage(_sitk_image(b), str(path))
    lf = read_label_field(path)
    assert lf.labels.dtype == np.int16
    np.testing.assert_array_equal(lf.labels, b.astype(np.int16))


@pytest.mark.parametrize("dtype", [np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32])
def test_accepted_integer_types(tmp_path: Path, dtype) -> None:
    path = tmp_path / "labels.mha"
    sitk.WriteImage(_sitk_image(_labels(dtype)), str(path))
    lf = read_label_field(path)
    assert lf.labels.dtype == dtype
    np.testing.assert_array_equal(lf.labels, _labels(dtype))


# --------------------------------------------------------------------------- the seed atlas


@pytest.mark.seed
def test_seed_atlas(seed_atlas: Path) -> None:
    start = time.perf_counter()
    lf = read_label_field(seed_atlas / "brain_segmentation.mha")
    seconds = time.perf_counter() - start
    print(f"seed atlas read in {seconds:.2f} s")
    assert lf.dims == (511, 511, 511)
    assert lf.spacing == (0.5, 0.5, 0.5)
    assert lf.origin == (-127.5, -127.5, 127.5)
    np.testing.assert_array_equal(lf.direction, np.eye(3))
    assert lf.labels.dtype == np.int16
    assert lf.labels.flags.f_contiguous
    assert int(np.count_nonzero(lf.labels)) == 10_401_976
    if not os.environ.get("CI"):
        assert seconds < 5.0  # about 0.5 s here; generous for slow machines

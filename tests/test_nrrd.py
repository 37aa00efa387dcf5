"""NRRD (.nrrd, .seg.nrrd) against pynrrd and SimpleITK: every encoding, both spaces,
detached data, legacy headers, and Slicer segmentations' names, colours and layers.

The synthetic volume (helpers.py) has distinct voxel values, anisotropic spacing, a non-zero
origin and a rotated + axis-permuted + flipped direction, so any transposed matrix, reversed
axis or misplaced origin shows up as a wrong world position or a wrong label at a known voxel.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from reader_volume import DIMS, DIRECTION, SPACING, TOL, VOXELS
from reader_volume import assert_matches_sitk as _assert_matches_sitk
from reader_volume import volume_labels as _labels
from reader_volume import volume_nrrd_header as _nrrd_header
from reader_volume import volume_sitk_image as _sitk_image
from reader_volume import volume_world as _expected_world

from label_volumes.convert.errors import InputError
from label_volumes.convert.readers import read_label_field

sitk = pytest.importorskip("SimpleITK")
nrrd = pytest.importorskip("nrrd")


@pytest.mark.parametrize("encoding", ["raw", "gzip", "bzip2", "ascii"])
@pytest.mark.parametrize(
    ("space", "expected"), [("right-anterior-superior", "RAS"), ("left-posterior-superior", "LPS")]
)
def test_nrrd_matches_simpleitk(tmp_path: Path, encoding: str, space: str, expected: str) -> None:
    path = tmp_path / "labels.nrrd"
    nrrd.write(str(path), _labels(), _nrrd_header(space, encoding))
    lf = read_label_field(path)
    assert lf.space == expected
    np.testing.assert_array_equal(lf.labels, nrrd.read(str(path))[0])
    if encoding != "bzip2":  # ITK's NRRD reader has no bzip2
        _assert_matches_sitk(path, flip_xy=expected == "RAS")
    for ijk in VOXELS:
        np.testing.assert_allclose(lf.world_of(ijk)[0], _expected_world(DIRECTION, ijk), atol=TOL)


@pytest.mark.parametrize("compress", [False, True])
def test_nrrd_written_by_itk(tmp_path: Path, compress: bool) -> None:
    path = tmp_path / "labels.nrrd"
    sitk.WriteImage(_sitk_image(_labels(np.uint16)), str(path), useCompression=compress)
    lf = read_label_field(path)
    assert lf.space == "LPS"
    np.testing.assert_array_equal(lf.labels, _labels(np.uint16))
    _assert_matches_sitk(path)


def test_nrrd_big_endian_and_legacy_spacings(tmp_path: Path) -> None:
    path = tmp_path / "labels.nrrd"
    header = {"spacings": list(SPACING), "endian": "big", "encoding": "raw"}
    nrrd.write(str(path), _labels(np.uint16), header)
    lf = read_label_field(path)
    assert lf.space == "unknown"
    assert lf.spacing == SPACING
    assert lf.origin == (0.0, 0.0, 0.0)
    assert lf.labels.dtype == np.uint16
    np.testing.assert_array_equal(lf.labels, _labels(np.uint16))


def test_nrrd_detached_data_file(tmp_path: Path) -> None:
    path = tmp_path / "labels.nrrd"
    (tmp_path / "labels.raw.gz").write_bytes(gzip.compress(_labels().tobytes(order="F")))
    path.write_text(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 7 5 4\nencoding: gzip\nendian: little\n"
        "space: left-posterior-superior\nspace origin: (10,-20,30)\n"
        "space directions: (0.5,0,0) (0,0.7,0) (0,0,1.3)\ndata file: labels.raw.gz\n"
    )
    lf = read_label_field(path)
    np.testing.assert_array_equal(lf.labels, _labels())
    assert lf.space == "LPS"
    _assert_matches_sitk(path)


def _seg_header(layers: int = 1) -> dict:
    header = _nrrd_header("right-anterior-superior", "gzip")
    segments = [("Left hippocampus", "0.1 0.2 0.3", 5), ("Brain stem", "1 0.5 0", 140)]
    for n, (name, color, value) in enumerate(segments):
        header[f"Segment{n}_Name"] = name
        header[f"Segment{n}_Color"] = color
        header[f"Segment{n}_LabelValue"] = str(value)
        header[f"Segment{n}_Layer"] = str(min(n, layers - 1))
        header[f"Segment{n}_ID"] = f"Segment_{n}"
    return header


def test_seg_nrrd_segment_names_and_colours(tmp_path: Path) -> None:
    path = tmp_path / "brain.seg.nrrd"
    nrrd.write(str(path), _labels(np.uint8), _seg_header())
    lf = read_label_field(path)
    assert set(lf.segments) == {5, 140}
    assert lf.segments[5].name == "Left hippocampus"
    assert lf.segments[5].color == pytest.approx((0.1, 0.2, 0.3))
    assert lf.segments[140].name == "Brain stem"
    assert lf.segments[140].color == pytest.approx((1.0, 0.5, 0.0))
    assert lf.space == "RAS"
    _assert_matches_sitk(path, flip_xy=True)


def test_seg_nrrd_with_several_layers_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "brain.seg.nrrd"
    header = _seg_header(layers=2)
    header["space directions"] = np.vstack([np.full(3, np.nan), header["space directions"]])
    header["kinds"] = ["list", "domain", "domain", "domain"]
    data = np.stack([_labels(np.uint8), _labels(np.uint8)])
    nrrd.write(str(path), data, header)
    with pytest.raises(InputError, match=r"brain\.seg\.nrrd.*2 layers.*overlapping"):
        read_label_field(path)


def test_nrrd_singleton_list_axis_is_squeezed(tmp_path: Path) -> None:
    path = tmp_path / "brain.seg.nrrd"
    header = _seg_header()
    header["space directions"] = np.vstack([np.full(3, np.nan), header["space directions"]])
    header["kinds"] = ["list", "domain", "domain", "domain"]
    nrrd.write(str(path), _labels(np.uint8)[None], header)
    lf = read_label_field(path)
    assert lf.dims == DIMS
    np.testing.assert_array_equal(lf.labels, _labels(np.uint8))
    for ijk in VOXELS:
        np.testing.assert_allclose(lf.world_of(ijk)[0], _expected_world(DIRECTION, ijk), atol=TOL)

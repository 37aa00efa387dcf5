"""NIfTI (.nii, .nii.gz) against nibabel: sform and qform, both qfac signs, files written by
ITK, no transform at all, NIfTI-2, metre units and scaled integers.

The synthetic volume (helpers.py) has distinct voxel values, anisotropic spacing, a non-zero
origin and a rotated + axis-permuted + flipped direction, so any transposed matrix, reversed
axis or misplaced origin shows up as a wrong world position or a wrong label at a known voxel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reader_volume import DIRECTION, DIRECTION_PROPER, SPACING, TOL, VOXELS
from reader_volume import volume_labels as _labels
from reader_volume import volume_nifti_affine as _affine
from reader_volume import volume_sitk_image as _sitk_image

from label_volumes.convert.readers import read_label_field

sitk = pytest.importorskip("SimpleITK")
nib = pytest.importorskip("nibabel")


def _assert_matches_nibabel(path: Path, affine: np.ndarray, scale: float = 1.0) -> None:
    lf = read_label_field(path)
    img = nib.load(str(path))
    data = np.asanyarray(img.dataobj)
    assert lf.space == "RAS"
    assert lf.dims == img.shape
    for ijk in VOXELS:
        world = (affine @ np.array([*ijk, 1.0]))[:3] * scale
        np.testing.assert_allclose(lf.world_of(ijk)[0], world, atol=TOL)
        assert lf.labels[ijk] == data[ijk]


@pytest.mark.parametrize("name", ["labels.nii", "labels.nii.gz"])
@pytest.mark.parametrize("transform", ["sform", "qform"])
@pytest.mark.parametrize("direction", [DIRECTION, DIRECTION_PROPER], ids=["qfac-1", "qfac+1"])
def test_nifti_matches_nibabel(tmp_path: Path, name: str, transform: str, direction) -> None:
    path = tmp_path / name
    img = nib.Nifti1Image(_labels(), _affine(direction))
    img.set_sform(_affine(direction), code=1 if transform == "sform" else 0)
    img.set_qform(_affine(direction), code=1 if transform == "qform" else 0)
    nib.save(img, str(path))
    loaded = nib.load(str(path))
    affine = loaded.get_sform() if transform == "sform" else loaded.get_qform()
    assert loaded.header["pixdim"][0] == (-1 if np.linalg.det(direction) < 0 else 1)
    _assert_matches_nibabel(path, affine)
    np.testing.assert_array_equal(read_label_field(path).labels, _labels())


@pytest.mark.parametrize("name", ["labels.nii", "labels.nii.gz"])
def test_nifti_written_by_itk(tmp_path: Path, name: str) -> None:
    """ITK writes LPS -> RAS itself; nibabel's affine is the reference for the file's RAS."""
    path = tmp_path / name
    sitk.WriteImage(_sitk_image(_labels()), str(path))
    _assert_matches_nibabel(path, nib.load(str(path)).affine)
    np.testing.assert_array_equal(read_label_field(path).labels, _labels())


def test_nifti_sform_wins_over_a_different_qform(tmp_path: Path) -> None:
    path = tmp_path / "labels.nii"
    img = nib.Nifti1Image(_labels(), _affine(DIRECTION))
    img.set_qform(_affine(DIRECTION_PROPER), code=1)
    img.set_sform(_affine(DIRECTION), code=2)
    nib.save(img, str(path))
    _assert_matches_nibabel(path, nib.load(str(path)).get_sform())


def test_nifti_without_transform_uses_pixdim(tmp_path: Path) -> None:
    path = tmp_path / "labels.nii"
    img = nib.Nifti1Image(_labels(), None)
    img.header.set_zooms(SPACING)
    img.set_sform(None, code=0)
    img.set_qform(None, code=0)
    nib.save(img, str(path))
    lf = read_label_field(path)
    assert lf.origin == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(lf.spacing, SPACING)
    np.testing.assert_array_equal(lf.direction, np.eye(3))


def test_nifti2_and_metre_units(tmp_path: Path) -> None:
    path = tmp_path / "labels.nii"
    img = nib.Nifti2Image(_labels(np.int32), _affine(DIRECTION))
    img.header.set_xyzt_units("meter")
    nib.save(img, str(path))
    _assert_matches_nibabel(path, nib.load(str(path)).affine, scale=1000.0)


def test_nifti_scaled_integers(tmp_path: Path) -> None:
    path = tmp_path / "labels.nii"
    img = nib.Nifti1Image(_labels(), _affine(DIRECTION))
    img.header.set_slope_inter(2.0, 1.0)
    nib.save(img, str(path))
    lf = read_label_field(path)
    np.testing.assert_array_equal(lf.labels, nib.load(str(path)).get_fdata())
    assert lf.labels.dtype == np.uint16  # 3..281

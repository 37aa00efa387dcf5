"""The synthetic volume of the reader tests (test_metaimage, test_nrrd, test_nifti, test_vti,
test_reader_errors) and its writers for every format.

Distinct voxel values 1..140, anisotropic spacing, a non-zero origin and a rotated +
axis-permuted + flipped direction, so any transposed matrix, reversed axis or misplaced origin
shows up as a wrong world position or a wrong label at a known voxel. SimpleITK and VTK are
imported by the helpers that need them only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from label_volumes.convert.readers import read_label_field

from helpers import rotation

__all__ = [
    "DIMS",
    "DIRECTION",
    "DIRECTION_PROPER",
    "ORIGIN",
    "SPACING",
    "TOL",
    "VOXELS",
    "assert_matches_sitk",
    "volume_labels",
    "volume_nifti_affine",
    "volume_nrrd_header",
    "volume_sitk_image",
    "volume_vti_image",
    "volume_world",
]


DIMS = (7, 5, 4)
SPACING = (0.5, 0.7, 1.3)
ORIGIN = (10.0, -20.0, 30.0)
#: The voxels compared with the reference readers: the corners and two inside.
VOXELS = [(0, 0, 0), (6, 0, 0), (0, 4, 0), (0, 0, 3), (6, 4, 3), (3, 2, 1), (5, 1, 2)]
#: World positions agree to this many mm.
TOL = 1e-4
_PERMUTE = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float)
#: Rotation (0.5 rad about (1, 2, 3)) x axis permutation x flip of j: det = -1.
DIRECTION = rotation((1, 2, 3), 0.5) @ _PERMUTE @ np.diag([1.0, -1.0, 1.0])
#: A proper rotation with a permutation (det = +1), for the qfac = +1 NIfTI path.
DIRECTION_PROPER = rotation((-2, 1, 0.5), 1.1) @ _PERMUTE


def volume_labels(dtype=np.int16) -> np.ndarray:
    """Distinct values 1..140 indexed [i, j, k] (Fortran order: i fastest)."""
    n = int(np.prod(DIMS))
    return np.arange(1, n + 1, dtype=dtype).reshape(DIMS, order="F")


def volume_world(direction: np.ndarray, ijk) -> np.ndarray:
    """World mm of voxel ``ijk`` of the volume with ``direction``, computed by hand."""
    return np.asarray(ORIGIN) + direction @ (np.asarray(SPACING) * np.asarray(ijk, float))


def volume_sitk_image(a: np.ndarray, direction: np.ndarray = DIRECTION):
    """``a`` (indexed [i, j, k]) as a SimpleITK image with the volume's geometry."""
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(np.ascontiguousarray(a.transpose(2, 1, 0)))
    img.SetSpacing(SPACING)
    img.SetOrigin(ORIGIN)
    img.SetDirection(direction.flatten().tolist())
    return img


def assert_matches_sitk(path: Path, flip_xy: bool = False) -> None:
    """Our world positions and labels equal SimpleITK's at every test voxel."""
    import SimpleITK as sitk

    lf = read_label_field(path)
    ref = sitk.ReadImage(str(path))
    assert lf.dims == ref.GetSize()
    for ijk in VOXELS:
        world = np.array(ref.TransformIndexToPhysicalPoint(ijk))
        if flip_xy:  # ITK turns RAS files into LPS; we keep the file's own RAS
            world[:2] *= -1
        np.testing.assert_allclose(lf.world_of(ijk)[0], world, atol=TOL)
        assert lf.labels[ijk] == ref.GetPixel(ijk)


def volume_nrrd_header(space: str, encoding: str, direction: np.ndarray = DIRECTION) -> dict:
    """A pynrrd header with the volume's geometry in ``space``."""
    return {
        "space": space,
        "space directions": (direction @ np.diag(SPACING)).T,  # one row per index axis
        "space origin": np.array(ORIGIN),
        "kinds": ["domain"] * 3,
        "encoding": encoding,
    }


def volume_nifti_affine(direction: np.ndarray) -> np.ndarray:
    """The 4x4 NIfTI affine of the volume's geometry with ``direction``."""
    affine = np.eye(4)
    affine[:3, :3] = direction @ np.diag(SPACING)
    affine[:3, 3] = ORIGIN
    return affine


def volume_vti_image(extent_start=(2, -1, 0)):
    """The volume as a vtkImageData whose extent starts at ``extent_start``."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData

    x0, y0, z0 = extent_start
    image = vtkImageData()
    nx, ny, nz = DIMS
    image.SetExtent(x0, x0 + nx - 1, y0, y0 + ny - 1, z0, z0 + nz - 1)
    image.SetSpacing(SPACING)
    image.SetOrigin(ORIGIN)
    image.SetDirectionMatrix(DIRECTION.flatten().tolist())
    scalars = numpy_to_vtk(volume_labels().ravel(order="F"), deep=1)
    scalars.SetName("labels")
    image.GetPointData().SetScalars(scalars)
    return image

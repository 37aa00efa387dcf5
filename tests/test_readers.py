"""read_label_field against independent readers (SimpleITK, nibabel, pynrrd) in every format.

Every synthetic volume has distinct voxel values, anisotropic spacing, a non-zero origin and a
rotated + axis-permuted + flipped direction, so any transposed matrix, reversed axis or
misplaced origin shows up as a wrong world position or a wrong label at a known voxel.
"""

from __future__ import annotations

import gzip
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.errors import InputError
from label_volumes.convert.readers import read_label_field

from helpers import rotation

sitk = pytest.importorskip("SimpleITK")
nib = pytest.importorskip("nibabel")
nrrd = pytest.importorskip("nrrd")

DIMS = (7, 5, 4)
SPACING = (0.5, 0.7, 1.3)
ORIGIN = (10.0, -20.0, 30.0)
VOXELS = [(0, 0, 0), (6, 0, 0), (0, 4, 0), (0, 0, 3), (6, 4, 3), (3, 2, 1), (5, 1, 2)]
TOL = 1e-4


# Rotation (0.5 rad about (1, 2, 3)) x axis permutation x flip of j: det = -1.
PERMUTE = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float)
FLIP = np.diag([1.0, -1.0, 1.0])
DIRECTION = rotation((1, 2, 3), 0.5) @ PERMUTE @ FLIP
# A proper rotation with a permutation (det = +1), for the qfac = +1 NIfTI path.
DIRECTION_PROPER = rotation((-2, 1, 0.5), 1.1) @ PERMUTE


def _labels(dtype=np.int16) -> np.ndarray:
    """Distinct values 1..140 indexed [i, j, k] (Fortran order: i fastest)."""
    n = int(np.prod(DIMS))
    return np.arange(1, n + 1, dtype=dtype).reshape(DIMS, order="F")


def _expected_world(direction: np.ndarray, ijk) -> np.ndarray:
    return np.asarray(ORIGIN) + direction @ (np.asarray(SPACING) * np.asarray(ijk, float))


def _sitk_image(a: np.ndarray, direction: np.ndarray = DIRECTION):
    img = sitk.GetImageFromArray(np.ascontiguousarray(a.transpose(2, 1, 0)))
    img.SetSpacing(SPACING)
    img.SetOrigin(ORIGIN)
    img.SetDirection(direction.flatten().tolist())
    return img


def _assert_matches_sitk(path: Path, flip_xy: bool = False) -> None:
    """Our world positions and labels equal SimpleITK's at every test voxel."""
    lf = read_label_field(path)
    ref = sitk.ReadImage(str(path))
    assert lf.dims == ref.GetSize()
    for ijk in VOXELS:
        world = np.array(ref.TransformIndexToPhysicalPoint(ijk))
        if flip_xy:  # ITK turns RAS files into LPS; we keep the file's own RAS
            world[:2] *= -1
        np.testing.assert_allclose(lf.world_of(ijk)[0], world, atol=TOL)
        assert lf.labels[ijk] == ref.GetPixel(ijk)


# --------------------------------------------------------------------------- MetaImage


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


# --------------------------------------------------------------------------- NRRD


def _nrrd_header(space: str, encoding: str, direction: np.ndarray = DIRECTION) -> dict:
    return {
        "space": space,
        "space directions": (direction @ np.diag(SPACING)).T,  # one row per index axis
        "space origin": np.array(ORIGIN),
        "kinds": ["domain"] * 3,
        "encoding": encoding,
    }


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


# --------------------------------------------------------------------------- NIfTI


def _affine(direction: np.ndarray) -> np.ndarray:
    affine = np.eye(4)
    affine[:3, :3] = direction @ np.diag(SPACING)
    affine[:3, 3] = ORIGIN
    return affine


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


# --------------------------------------------------------------------------- VTI


def _vti_reference(extent_start=(2, -1, 0)):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData

    x0, y0, z0 = extent_start
    image = vtkImageData()
    nx, ny, nz = DIMS
    image.SetExtent(x0, x0 + nx - 1, y0, y0 + ny - 1, z0, z0 + nz - 1)
    image.SetSpacing(SPACING)
    image.SetOrigin(ORIGIN)
    image.SetDirectionMatrix(DIRECTION.flatten().tolist())
    scalars = numpy_to_vtk(_labels().ravel(order="F"), deep=1)
    scalars.SetName("labels")
    image.GetPointData().SetScalars(scalars)
    return image


@pytest.mark.parametrize("mode", ["Ascii", "Binary", "Appended"])
def test_vti_written_by_vtk(tmp_path: Path, mode: str) -> None:
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    image = _vti_reference()
    path = tmp_path / "labels.vti"
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    getattr(writer, f"SetDataModeTo{mode}")()
    writer.Write()
    lf = read_label_field(path)
    assert lf.space == "unknown"
    np.testing.assert_array_equal(lf.labels, _labels())
    x0, y0, z0 = image.GetExtent()[0::2]
    for i, j, k in VOXELS:
        world = [0.0, 0.0, 0.0]
        image.TransformIndexToPhysicalPoint([i + x0, j + y0, k + z0], world)
        np.testing.assert_allclose(lf.world_of((i, j, k))[0], world, atol=TOL)


def test_vti_hand_written_direction(tmp_path: Path) -> None:
    """An ASCII .vti written by hand: Direction is row-major, its columns the index axes."""
    path = tmp_path / "labels.vti"
    values = " ".join(str(v) for v in _labels().ravel(order="F"))
    direction = " ".join(f"{v:.17g}" for v in DIRECTION.flatten())
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
        'byte_order="LittleEndian">\n'
        f'  <ImageData WholeExtent="0 6 0 4 0 3" Origin="{" ".join(map(str, ORIGIN))}" '
        f'Spacing="{" ".join(map(str, SPACING))}" Direction="{direction}">\n'
        '    <Piece Extent="0 6 0 4 0 3">\n      <PointData Scalars="labels">\n'
        f'        <DataArray type="Int16" Name="labels" format="ascii">{values}</DataArray>\n'
        "      </PointData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n"
    )
    lf = read_label_field(path)
    np.testing.assert_array_equal(lf.labels, _labels())
    for ijk in VOXELS:
        np.testing.assert_allclose(lf.world_of(ijk)[0], _expected_world(DIRECTION, ijk), atol=TOL)


# --------------------------------------------------------------------------- refusals


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nowhere\.mha: no such file"):
        read_label_field(tmp_path / "nowhere.mha")


def test_unknown_extension(tmp_path: Path) -> None:
    path = tmp_path / "labels.tif"
    path.write_bytes(b"II*\0")
    with pytest.raises(InputError, match=r"labels\.tif: unknown label field type"):
        read_label_field(path)


@pytest.mark.parametrize(
    ("name", "what"),
    [
        ("junk.mha", "not a MetaImage file"),
        ("junk.mhd", "not a MetaImage file"),
        ("junk.nrrd", "not a NRRD file"),
        ("junk.nii", "not a NIfTI file"),
        ("junk.vti", "not a VTK XML image data file"),
        ("junk.mgz", "not a FreeSurfer MGH file"),
        ("junk.mgh", "not a FreeSurfer MGH file"),
    ],
)
def test_garbage_is_refused(tmp_path: Path, name: str, what: str) -> None:
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(1).bytes(1000))
    with pytest.raises(InputError, match=rf"{re.escape(name)}: {what} \("):
        read_label_field(path)


def test_garbage_nii_gz_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "junk.nii.gz"
    path.write_bytes(np.random.default_rng(1).bytes(1000))
    with pytest.raises(InputError, match=r"junk\.nii\.gz: cannot read"):
        read_label_field(path)


def _write(path: Path) -> None:
    """A valid label file of the type its name says."""
    name = path.name
    if name.endswith((".mha", ".mhd")):
        sitk.WriteImage(_sitk_image(_labels()), str(path), useCompression="zip" in name)
    elif name.endswith(".nrrd"):
        enc = "gzip" if "gz" in name else "raw"
        nrrd.write(str(path), _labels(), _nrrd_header("left-posterior-superior", enc))
    elif name.endswith((".nii", ".nii.gz")):
        nib.save(nib.Nifti1Image(_labels(), _affine(DIRECTION)), str(path))
    elif name.endswith(".vti"):
        from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

        writer = vtkXMLImageDataWriter()
        writer.SetFileName(str(path))
        writer.SetInputData(_vti_reference())
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        writer.Write()


@pytest.mark.parametrize(
    "name", ["raw.mha", "zip.mha", "raw.nrrd", "gz.nrrd", "raw.nii", "raw.nii.gz", "app.vti"]
)
def test_truncated_file_is_refused(tmp_path: Path, name: str, capfd) -> None:
    path = tmp_path / name
    _write(path)
    path.write_bytes(path.read_bytes()[:-60])
    with pytest.raises(InputError, match=rf"{name}: .*(truncated|cannot read)"):
        read_label_field(path)
    assert "ERR" not in capfd.readouterr().err  # VTK's error output is captured, not printed


def test_mhd_with_missing_raw_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "labels.mhd"
    _write(path)
    (tmp_path / "labels.raw").unlink()
    with pytest.raises(InputError, match=r"labels\.mhd: its data file 'labels\.raw' is missing"):
        read_label_field(path)


def test_several_components_are_refused(tmp_path: Path) -> None:
    mha = tmp_path / "rgb.mha"
    vec = np.stack([_labels()] * 3, axis=-1).transpose(2, 1, 0, 3)
    sitk.WriteImage(sitk.GetImageFromArray(np.ascontiguousarray(vec), isVector=True), str(mha))
    with pytest.raises(InputError, match=r"rgb\.mha: voxels have 3 components"):
        read_label_field(mha)
    nrrd_path = tmp_path / "vec.nrrd"
    header = {"kinds": ["vector", "domain", "domain", "domain"], "encoding": "raw"}
    nrrd.write(str(nrrd_path), np.stack([_labels()] * 2), header)
    with pytest.raises(InputError, match=r"vec\.nrrd: voxels have 2 components"):
        read_label_field(nrrd_path)
    nii = tmp_path / "vec.nii"
    nib.save(nib.Nifti1Image(_labels()[..., None, None].repeat(2, axis=4), np.eye(4)), str(nii))
    with pytest.raises(InputError, match=r"vec\.nii: voxels have several components"):
        read_label_field(nii)


def test_4d_is_refused(tmp_path: Path) -> None:
    nii = tmp_path / "time.nii"
    nib.save(nib.Nifti1Image(np.stack([_labels()] * 2, axis=-1), np.eye(4)), str(nii))
    with pytest.raises(InputError, match=r"time\.nii: the image is 4D"):
        read_label_field(nii)
    mha = tmp_path / "time.mha"
    sitk.WriteImage(sitk.JoinSeries([_sitk_image(_labels())] * 2), str(mha))
    with pytest.raises(InputError, match=r"time\.mha: the image is 4D"):
        read_label_field(mha)
    nrrd_path = tmp_path / "time.nrrd"
    header = {"kinds": ["domain", "domain", "domain", "time"], "encoding": "raw"}
    nrrd.write(str(nrrd_path), np.stack([_labels()] * 2, axis=-1), header)
    with pytest.raises(InputError, match=r"time\.nrrd: the image is 4D"):
        read_label_field(nrrd_path)


def test_non_integer_floats_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "float.mha"
    sitk.WriteImage(_sitk_image(_labels(np.float32) + 0.25), str(path))
    with pytest.raises(InputError, match=r"float\.mha: the voxels hold non-integer values"):
        read_label_field(path)
    nan = _labels(np.float32)
    nan[1, 1, 1] = np.nan
    sitk.WriteImage(_sitk_image(nan), str(path))
    with pytest.raises(InputError, match=r"float\.mha: the voxels hold non-integer values"):
        read_label_field(path)


@pytest.mark.parametrize("dtype", [np.int64, np.uint64])
def test_64_bit_integers_are_refused(tmp_path: Path, dtype) -> None:
    for name in ("big.mha", "big.nrrd", "big.nii"):
        path = tmp_path / name
        if name.endswith(".mha"):
            sitk.WriteImage(_sitk_image(_labels(dtype)), str(path))
        elif name.endswith(".nrrd"):
            nrrd.write(str(path), _labels(dtype))
        else:
            nib.save(nib.Nifti1Image(_labels(dtype), np.eye(4), dtype=dtype), str(path))
        with pytest.raises(InputError, match=rf"{name}: .*not supported.*at most 32 bits"):
            read_label_field(path)


def test_uint32_labels_up_to_2_32_minus_1_are_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.mha"
    a = _labels(np.uint32)
    a[2, 2, 2] = 2**31
    a[1, 1, 1] = 2**32 - 1
    sitk.WriteImage(_sitk_image(a), str(path))
    labels = read_label_field(path).labels
    assert labels.dtype == np.uint32
    assert {2**31, 2**32 - 1} <= set(np.unique(labels).tolist())


@pytest.mark.parametrize("name", ["empty.mha", "empty.nrrd", "empty.nii", "empty.vti"])
def test_all_background_is_refused(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    zeros = np.zeros(DIMS, np.int16)
    if name.endswith(".mha"):
        sitk.WriteImage(_sitk_image(zeros), str(path))
    elif name.endswith(".nrrd"):
        nrrd.write(str(path), zeros)
    elif name.endswith(".nii"):
        nib.save(nib.Nifti1Image(zeros, np.eye(4)), str(path))
    else:
        path.write_text(
            '<VTKFile type="ImageData" version="1.0"><ImageData WholeExtent="0 1 0 1 0 1" '
            'Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 1 0 1 0 1"><PointData '
            'Scalars="l"><DataArray type="UInt8" Name="l" format="ascii">0 0 0 0 0 0 0 0'
            "</DataArray></PointData></Piece></ImageData></VTKFile>"
        )
    with pytest.raises(InputError, match=rf"{name}: every voxel is background"):
        read_label_field(path)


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

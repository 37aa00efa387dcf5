"""What read_label_field refuses, in every format, with a message naming the file: missing,
unknown, garbage or truncated files, several components, 4D, non-integer floats, 64-bit
integers, all background; and the widest labels it still reads (uint32 up to 2**32 - 1)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from reader_volume import DIMS, DIRECTION
from reader_volume import volume_labels as _labels
from reader_volume import volume_nifti_affine as _affine
from reader_volume import volume_nrrd_header as _nrrd_header
from reader_volume import volume_sitk_image as _sitk_image
from reader_volume import volume_vti_image as _vti_reference

from label_volumes.convert.errors import InputError
from label_volumes.convert.readers import read_label_field

sitk = pytest.importorskip("SimpleITK")
nib = pytest.importorskip("nibabel")
nrrd = pytest.importorskip("nrrd")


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


#: What each cut file (60 bytes short) is refused with. The volume's 140 voxels are 280 bytes of
#: int16: 220 of them remain in a raw file, 110 voxels; a .nii has 352 bytes of header first.
TRUNCATED = {
    "raw.mha": r"the voxel data is truncated \(220 of 280 bytes in raw\.mha\)",
    "zip.mha": r"the voxel data is truncated \(\d+ of \d+ bytes in zip\.mha\)",
    "raw.nrrd": r"the voxel data is truncated \(110 of 140 voxels\)",
    "gz.nrrd": r"cannot read the file \(Compressed file ended before the end-of-stream marker",
    "raw.nii": r"the voxel data is truncated \(572 of 632 bytes\)",
    "raw.nii.gz": r"cannot read the file \(Compressed file ended before the end-of-stream marker",
    "app.vti": r"cannot read the voxel data \(Error reading extent 2 8 -1 3 0 3 from piece 0\)",
}


@pytest.mark.parametrize("name", list(TRUNCATED))
def test_truncated_file_is_refused(tmp_path: Path, name: str, capfd) -> None:
    path = tmp_path / name
    _write(path)
    path.write_bytes(path.read_bytes()[:-60])
    with pytest.raises(InputError, match=rf"^{re.escape(str(path))}: {TRUNCATED[name]}"):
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
    np.testing.assert_array_equal(labels, a)  # every voxel, the two widest labels among them
    assert labels[1, 1, 1] == 2**32 - 1 and labels[2, 2, 2] == 2**31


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

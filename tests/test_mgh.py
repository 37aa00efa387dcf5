"""FreeSurfer MGH (.mgz, .mgh) against nibabel's MGHImage and FreeSurfer's own vox2ras rules.

Volumes have distinct voxel values, anisotropic voxel sizes, a non-zero centre RAS and rotated,
permuted and flipped direction cosines (negative determinant, as FreeSurfer's conformed LIA
volumes have), so a transposed Mdc, a wrong centre or a reversed axis shows up as a wrong world
position or a wrong label at a known voxel.
"""

from __future__ import annotations

import gzip
import struct
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.errors import InputError
from label_volumes.convert.readers import read_label_field

from helpers import rotation

nib = pytest.importorskip("nibabel")

DIMS = (7, 5, 4)
SPACING = (0.5, 0.7, 1.3)
VOXELS = [(0, 0, 0), (6, 0, 0), (0, 4, 0), (0, 0, 3), (6, 4, 3), (3, 2, 1), (5, 1, 2)]
TOL = 1e-4
# FreeSurfer's conformed orientation (LIA): x to the left, y inferior, z anterior; det = -1.
LIA = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


# Rotation (0.4 rad about (1, -2, 3)) x the LIA permutation-and-flip: det = -1.
DIRECTION = rotation((1, -2, 3), 0.4) @ LIA


def _affine(direction: np.ndarray = DIRECTION, origin=(10.0, -20.0, 30.0)) -> np.ndarray:
    affine = np.eye(4)
    affine[:3, :3] = direction @ np.diag(SPACING)
    affine[:3, 3] = origin
    return affine


def _labels(dtype) -> np.ndarray:
    """Distinct values indexed [i, j, k], 1..140 (offset for the wide types)."""
    n = int(np.prod(DIMS))
    values = np.arange(1, n + 1)
    if np.dtype(dtype) == np.int32:
        values = values + 100_000
    elif np.dtype(dtype) == np.int16:
        values = values - 70  # negative labels too
    return values.astype(dtype).reshape(DIMS, order="F")


def _save(path: Path, data: np.ndarray, affine: np.ndarray | None = None) -> None:
    nib.save(nib.MGHImage(data, _affine() if affine is None else affine), str(path))


def _patch(path: Path, offset: int, fmt: str, *values) -> None:
    """Overwrite big-endian header fields of an .mgh or .mgz file in place."""
    compressed = path.suffix == ".mgz"
    raw = bytearray(gzip.decompress(path.read_bytes()) if compressed else path.read_bytes())
    struct.pack_into(">" + fmt, raw, offset, *values)
    path.write_bytes(gzip.compress(bytes(raw)) if compressed else bytes(raw))


def _assert_matches_nibabel(path: Path, affine: np.ndarray | None = None) -> None:
    lf = read_label_field(path)
    img = nib.load(str(path))
    data = np.asanyarray(img.dataobj)
    affine = img.affine if affine is None else affine
    assert lf.space == "RAS"
    assert lf.dims == img.shape
    for ijk in VOXELS:
        np.testing.assert_allclose(lf.world_of(ijk)[0], (affine @ [*ijk, 1.0])[:3], atol=TOL)
        assert lf.labels[ijk] == data[ijk]
    np.testing.assert_array_equal(lf.labels, data)


@pytest.mark.parametrize("name", ["labels.mgz", "labels.mgh"])
@pytest.mark.parametrize(
    ("dtype", "code"),
    [(np.uint8, 0), (np.int32, 1), (np.float32, 3), (np.int16, 4), (np.uint16, 10)],
    ids=["uchar", "int", "float", "short", "ushort"],
)
def test_mgh_matches_nibabel(tmp_path: Path, name: str, dtype, code: int) -> None:
    path = tmp_path / name
    _save(path, _labels(dtype))
    assert nib.load(str(path)).header["type"] == code
    np.testing.assert_allclose(nib.load(str(path)).affine, _affine(), atol=TOL)
    _assert_matches_nibabel(path)
    lf = read_label_field(path)
    np.testing.assert_allclose(lf.spacing, SPACING, atol=1e-6)
    np.testing.assert_allclose(lf.direction, DIRECTION, atol=1e-6)
    expected = np.uint8 if dtype == np.float32 else dtype  # integral floats: smallest type
    assert lf.labels.dtype == expected


def test_mgh_conformed_lia_volume(tmp_path: Path) -> None:
    """A FreeSurfer-style conformed volume: LIA, 1 mm, centre RAS off zero."""
    path = tmp_path / "aseg.mgz"
    affine = np.eye(4)
    affine[:3, :3] = LIA
    affine[:3, 3] = (3.5, -12.0, 8.25)
    _save(path, _labels(np.int32), affine)
    _assert_matches_nibabel(path)
    assert np.linalg.det(read_label_field(path).direction) < 0


def test_mgh_header_fields_by_hand(tmp_path: Path) -> None:
    """Mdc is stored x_r x_a x_s y_r ...: rows are the index axes; centre RAS sits at dims/2."""
    path = tmp_path / "hand.mgh"
    x_axis, y_axis, z_axis = DIRECTION.T  # the world directions of i, j, k
    c_ras = (1.0, 2.0, 3.0)
    header = struct.pack(
        ">7ih3f9f3f", 1, *DIMS, 1, 4, 0, 1, *SPACING, *x_axis, *y_axis, *z_axis, *c_ras
    )
    data = _labels(np.int16).astype(">i2").tobytes(order="F")
    path.write_bytes(header.ljust(284, b"\0") + data)
    lf = read_label_field(path)
    np.testing.assert_array_equal(lf.labels, _labels(np.int16))
    m = DIRECTION @ np.diag(SPACING)
    for ijk in VOXELS:
        world = np.asarray(c_ras) + m @ (np.asarray(ijk, float) - np.asarray(DIMS) / 2)
        np.testing.assert_allclose(lf.world_of(ijk)[0], world, atol=TOL)


@pytest.mark.parametrize("name", ["norasgood.mgz", "norasgood.mgh"])
def test_mgh_without_good_ras_uses_freesurfers_coronal_default(tmp_path: Path, name) -> None:
    """goodRASFlag 0: FreeSurfer's mghRead ignores the stored geometry and uses 1 mm voxels,
    LIA direction cosines and centre RAS 0 (setDirectionCosine(MRI_CORONAL)).

    The reference is nibabel's affine for that default written explicitly (goodRASFlag 1);
    nibabel's own goodRASFlag-0 fallback stores the same matrix transposed (LSP), so it is not
    used here.
    """
    path = tmp_path / name
    _save(path, _labels(np.uint8))  # rotated, anisotropic geometry in the header...
    _patch(path, 28, "h", 0)  # ...declared invalid
    explicit = tmp_path / ("explicit" + path.suffix)
    _save(explicit, _labels(np.uint8))
    _patch(explicit, 30, "3f9f3f", 1, 1, 1, *LIA.T.flatten(), 0, 0, 0)
    reference = nib.load(str(explicit)).affine
    np.testing.assert_allclose(reference[:3, :3], LIA)
    np.testing.assert_allclose(reference[:3, 3], -LIA @ (np.asarray(DIMS) / 2))
    _assert_matches_nibabel(path, reference)
    lf = read_label_field(path)
    assert lf.spacing == (1.0, 1.0, 1.0)
    np.testing.assert_array_equal(lf.direction, LIA)


def test_mgh_several_frames_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "frames.mgz"
    _save(path, np.stack([_labels(np.uint8)] * 3, axis=-1))
    with pytest.raises(InputError, match=r"frames\.mgz: the image is 4D \(3 frames\)"):
        read_label_field(path)


def test_mgh_unsupported_type_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "long.mgh"
    _save(path, _labels(np.int32))
    _patch(path, 20, "i", 2)
    with pytest.raises(InputError, match=r"long\.mgh: MGH long voxels are not a supported"):
        read_label_field(path)


@pytest.mark.parametrize(
    ("name", "keep"),
    [(n, k) for n in ("cut.mgz", "cut.mgh") for k in (50, 200, -60)] + [("cut.mgz", -5)],
)
def test_truncated_mgh_is_refused(tmp_path: Path, name: str, keep: int) -> None:
    """Cut in the header, in the voxels or (.mgz) in the gzip trailer, after the voxels.

    (A plain .mgh cut in its footer keeps every voxel; the footer is optional.)
    """
    path = tmp_path / name
    _save(path, _labels(np.int16))
    path.write_bytes(path.read_bytes()[:keep])
    with pytest.raises(InputError, match=rf"{name}: the (file|voxel data) is truncated"):
        read_label_field(path)


def test_corrupt_mgz_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "corrupt.mgz"
    _save(path, _labels(np.int16))
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(InputError, match=r"corrupt\.mgz: the compressed data is corrupt"):
        read_label_field(path)


def test_garbage_inside_a_gzip_stream_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "junk.mgz"
    path.write_bytes(gzip.compress(np.random.default_rng(2).bytes(1000)))
    with pytest.raises(InputError, match=r"junk\.mgz: not a FreeSurfer MGH file \(version"):
        read_label_field(path)

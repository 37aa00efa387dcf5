"""FreeSurfer MGH volumes (``.mgz`` gzip-compressed, ``.mgh`` plain): ``aseg.mgz`` and kin.

The format (https://surfer.nmr.mgh.harvard.edu/fswiki/FsTutorial/MghFormat): a big-endian
header at byte 0, the voxels at byte 284 (x fastest, then y, z, frame), then an optional footer
(scan parameters, tags). The header's geometry is the voxel sizes, the direction cosines of the
three index axes and the RAS position of the voxel at index ``dims / 2`` ("centre RAS"):

    vox2ras = [Mdc * delta | c_ras - Mdc * delta * dims / 2]

exactly as FreeSurfer (``MRIxfmCRS2XYZ``) and nibabel (``MGHHeader.get_affine``) compute it.
When ``goodRASFlag`` is not positive the header's geometry is not valid and FreeSurfer
(``mghRead``) uses its coronal default: 1 mm voxels, x to the left, y inferior, z anterior
(LIA) and centre RAS 0. nibabel 5 stores that default's matrix transposed (LSP); this module
follows FreeSurfer. World coordinates are scanner RAS in mm.
"""

from __future__ import annotations

import gzip
import struct
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..errors import InputError
from ._common import (
    READING,
    Peak,
    Raw,
    check_data_size,
    check_fits_memory,
    fortran_volume,
    read_voxels,
    reading_bytes,
)

DATA_OFFSET = 284
#: version, width, height, depth, nframes, type, dof, goodRASFlag, delta (3), Mdc (9), c_ras (3)
_HEADER = struct.Struct(">7ih3f9f3f")
#: FreeSurfer voxel type codes (MRI_UCHAR, MRI_INT, MRI_FLOAT, MRI_SHORT, MRI_USHRT).
_TYPES = {0: ">u1", 1: ">i4", 3: ">f4", 4: ">i2", 10: ">u2"}
_TYPE_NAMES = {2: "long", 5: "bitmap", 6: "tensor", 7: "float complex", 8: "double complex"}
#: FreeSurfer's default (coronal, LIA) direction cosines; columns are the index axes.
CORONAL = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_GZIP_MAGIC = b"\x1f\x8b"


def vox2ras(
    dims: tuple[int, int, int],
    delta: tuple[float, float, float],
    direction: np.ndarray,
    c_ras: tuple[float, float, float],
) -> np.ndarray:
    """The 4x4 voxel-index-to-RAS matrix from an MGH header's fields.

    ``direction`` holds the direction cosines of the index axes as columns (the transpose of
    the ``Mdc`` block as the file stores it: x_r x_a x_s y_r ...).
    """
    m = np.asarray(direction, dtype=float) * np.asarray(delta, dtype=float)[None, :]
    out = np.eye(4)
    out[:3, :3] = m
    out[:3, 3] = np.asarray(c_ras, dtype=float) - m @ (np.asarray(dims, dtype=float) / 2.0)
    return out


def _open(path: Path) -> BinaryIO:
    """The file as a binary stream, decompressed when it is gzip (``.mgz``, or a renamed one)."""
    with path.open("rb") as f:
        magic = f.read(2)
    if magic == _GZIP_MAGIC:
        return gzip.open(path, "rb")  # type: ignore[return-value]
    return path.open("rb")


def _check_header(fields: tuple, path: Path) -> tuple[tuple[int, int, int], np.dtype, int]:
    """Voxel counts, voxel type and goodRASFlag of a header, refusing 4D and unknown types."""
    _version, width, height, depth, nframes, code, _dof, good_ras = fields[:8]
    if min(width, height, depth, nframes) < 1:
        raise InputError(f"{path}: MGH dimensions {width}x{height}x{depth}x{nframes} are empty")
    if nframes > 1:
        raise InputError(f"{path}: the image is 4D ({nframes} frames); a 3D label field is needed")
    if code not in _TYPES:
        what = _TYPE_NAMES.get(code, f"type {code}")
        raise InputError(f"{path}: MGH {what} voxels are not a supported voxel type")
    return (width, height, depth), np.dtype(_TYPES[code]), good_ras


def read_mgh(path: Path, *, peak: Peak = READING) -> Raw:
    """FreeSurfer .mgz/.mgh: geometry from the header (FreeSurfer's vox2ras), space RAS; the
    voxels are read once the header shows that the run ``peak`` describes fits in memory.

    Raises:
        InputError: for a file that is not MGH, several frames (4D), an unsupported voxel
            type, or truncated or corrupt data.
    """
    try:
        with _open(path) as f:
            head = f.read(DATA_OFFSET)
            version = struct.unpack(">i", head[:4])[0] if len(head) >= 4 else None
            if version != 1:
                what = f"version {version}, not 1" if version is not None else "empty"
                raise InputError(f"{path}: not a FreeSurfer MGH file ({what})")
            if len(head) < DATA_OFFSET:
                raise InputError(
                    f"{path}: the file is truncated ({len(head)} of {DATA_OFFSET} header bytes)"
                )
            fields = _HEADER.unpack_from(head)
            dims, dtype, good_ras = _check_header(fields, path)
            count = dims[0] * dims[1] * dims[2]
            if not isinstance(f, gzip.GzipFile):  # refuse before allocating the volume
                check_data_size(path, DATA_OFFSET, count, dtype)
            check_fits_memory(path, count, dtype, peak, reading=reading_bytes(dtype))
            flat = read_voxels(f, dtype, count, path)
            while f.read(1 << 16):  # the footer: reading to the end checks a gzip stream's CRC
                pass
    except EOFError:
        raise InputError(f"{path}: the file is truncated (its gzip stream ends early)") from None
    except (gzip.BadGzipFile, zlib.error) as exc:
        raise InputError(f"{path}: the compressed data is corrupt ({exc})") from None
    if good_ras > 0:
        delta = fields[8:11]
        direction = np.array(fields[11:20], dtype=float).reshape(3, 3).T
        c_ras = fields[20:23]
    else:
        delta, direction, c_ras = (1.0, 1.0, 1.0), CORONAL, (0.0, 0.0, 0.0)
    matrix = vox2ras(dims, delta, direction, c_ras)
    spacing = np.linalg.norm(matrix[:3, :3], axis=0)
    if np.any(spacing == 0) or not np.all(np.isfinite(spacing)):
        raise InputError(f"{path}: the MGH header's voxel sizes or direction cosines are invalid")
    return Raw(fortran_volume(flat, dims), spacing, matrix[:3, 3], matrix[:3, :3] / spacing, "RAS")

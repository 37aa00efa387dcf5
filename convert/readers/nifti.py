"""NIfTI-1 and NIfTI-2 single files (``.nii``, ``.nii.gz``), header and data read here.

The header is parsed once, from the stream the data is then read from (gzip or not): no VTK.
(``vtkNIFTIImageReader`` reverses the slice order when qfac is -1, even if the sform is the
transform in use.) The transform is the sform, else the qform, else the voxel sizes alone;
units are converted to mm and the space is ``RAS``.

A 4D file is a label field over time (``dim[4]`` volumes, ``pixdim[4]`` apart in the time unit
of ``xyzt_units``): :func:`nifti_time` reads its header, :func:`read_nifti_volumes` its volumes
one at a time, in order, through the (gzip) stream (convert/series reads it so).
"""

from __future__ import annotations

import gzip
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..errors import InputError
from ._common import (
    READING,
    WIDE_INTEGERS,
    Peak,
    Raw,
    check_data_size,
    check_fits_memory,
    fortran_volume,
    read_voxels,
    reading_bytes,
    spacing_and_direction,
)

_NIFTI_LAYOUT = {
    1: {
        "dim": ("8h", 40),
        "datatype": ("h", 70),
        "pixdim": ("8f", 76),
        "vox_offset": ("f", 108),
        "scl_slope": ("f", 112),
        "scl_inter": ("f", 116),
        "xyzt_units": ("B", 123),
        "qform_code": ("h", 252),
        "sform_code": ("h", 254),
        "quatern": ("6f", 256),
        "srow": ("12f", 280),
        "magic": ("4s", 344),
    },
    2: {
        "magic": ("8s", 4),
        "datatype": ("h", 12),
        "dim": ("8q", 16),
        "pixdim": ("8d", 104),
        "vox_offset": ("q", 168),
        "scl_slope": ("d", 176),
        "scl_inter": ("d", 184),
        "qform_code": ("i", 344),
        "sform_code": ("i", 348),
        "quatern": ("6d", 352),
        "srow": ("12d", 400),
        "xyzt_units": ("i", 500),
    },
}
_NIFTI_TYPES = {2: "uint8", 4: "int16", 8: "int32", 16: "float32", 64: "float64"}
_NIFTI_TYPES.update({256: "int8", 512: "uint16", 768: "uint32"})
_NIFTI_REFUSED = {
    1024: f"int64 {WIDE_INTEGERS}",
    1280: f"uint64 {WIDE_INTEGERS}",
    128: "voxels have 3 components (RGB); a label field needs one",
    2304: "voxels have 4 components (RGBA); a label field needs one",
}
_NIFTI_UNITS_TO_MM = {0: 1.0, 1: 1000.0, 2: 1.0, 3: 0.001}


def _parse_header(head: bytes, path: Path) -> dict[str, Any]:
    """Parse a NIfTI-1 or NIfTI-2 header (either byte order) into a dict of fields.

    ``order`` is the byte order ("<" or ">") of the header and the data.
    """
    if len(head) < 348:
        raise InputError(f"{path}: not a NIfTI file (only {len(head)} header bytes)")
    for version, size in ((1, 348), (2, 540)):
        for order in "<>":
            if struct.unpack(order + "i", head[:4])[0] == size and len(head) >= size:
                layout = _NIFTI_LAYOUT[version]
                hdr = {
                    name: struct.unpack_from(order + fmt, head, at)
                    for name, (fmt, at) in layout.items()
                }
                hdr = {k: v[0] if len(v) == 1 else v for k, v in hdr.items()}
                hdr["version"], hdr["size"], hdr["order"] = version, size, order
                magic = hdr["magic"]
                if not (magic.startswith((b"n+1", b"n+2")) or magic.startswith(b"ni")):
                    raise InputError(f"{path}: not a NIfTI file (bad magic {magic!r})")
                if magic.startswith(b"ni"):
                    raise InputError(f"{path}: a .hdr/.img NIfTI pair is not supported here")
                return hdr
    raise InputError(f"{path}: not a NIfTI file (bad header size field)")


def _quaternion_matrix(b: float, c: float, d: float) -> np.ndarray:
    """The NIfTI qform rotation matrix from quaternion (b, c, d), a = sqrt(1 - b²-c²-d²)."""
    a2 = 1.0 - (b * b + c * c + d * d)
    if a2 < 1e-7:  # a 180° rotation: renormalise (b, c, d) as nifti1_io does
        norm = np.sqrt(b * b + c * c + d * d)
        b, c, d, a = b / norm, c / norm, d / norm, 0.0
    else:
        a = np.sqrt(a2)
    return np.array(
        [
            [a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
            [2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)],
            [2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b],
        ]
    )


def _sizes(hdr: dict[str, Any], path: Path) -> list[int]:
    """dim[1] .. dim[7] (1 past dim[0]), refusing an invalid dim[0]."""
    dim = hdr["dim"]
    ndim = int(dim[0])
    if not 1 <= ndim <= 7:
        raise InputError(f"{path}: NIfTI dim[0] = {ndim} is invalid")
    return [int(dim[n]) if n <= ndim else 1 for n in range(1, 8)]


def _dims(hdr: dict[str, Any], path: Path) -> tuple[int, int, int]:
    """The three voxel counts, refusing 4D, multi-component and empty images."""
    sizes = _sizes(hdr, path)
    if sizes[3] > 1:
        raise InputError(
            f"{path}: the image is 4D ({sizes[3]} volumes); a 3D label field is needed"
        )
    if any(n > 1 for n in sizes[4:]):
        raise InputError(f"{path}: voxels have several components; a label field needs one")
    if any(n < 1 for n in sizes[:3]):
        raise InputError(f"{path}: NIfTI dims {sizes[:3]} are empty")
    return sizes[0], sizes[1], sizes[2]


def _dtype(hdr: dict[str, Any], path: Path) -> np.dtype:
    """The voxel type in the file's byte order, refusing 64-bit integers and colours."""
    datatype = int(hdr["datatype"])
    if datatype in _NIFTI_REFUSED:
        raise InputError(f"{path}: {_NIFTI_REFUSED[datatype]}")
    if datatype not in _NIFTI_TYPES:
        raise InputError(f"{path}: NIfTI datatype {datatype} is not a supported voxel type")
    return np.dtype(_NIFTI_TYPES[datatype]).newbyteorder(hdr["order"])


def _transform(hdr: dict[str, Any], path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spacing, origin and direction in mm: from the sform, else the qform, else pixdim."""
    pixdim = hdr["pixdim"]
    to_mm = _NIFTI_UNITS_TO_MM.get(int(hdr["xyzt_units"]) & 7, 1.0)
    if hdr["sform_code"] > 0:
        srow = np.array(hdr["srow"], dtype=float).reshape(3, 4)
        matrix = srow[:, :3]
        spacing, direction = spacing_and_direction(
            matrix, path, "the NIfTI sform has a zero column"
        )
        origin = srow[:, 3]
    elif hdr["qform_code"] > 0:
        b, c, d, qx, qy, qz = hdr["quatern"]
        qfac = -1.0 if pixdim[0] < 0 else 1.0
        direction = _quaternion_matrix(b, c, d) @ np.diag([1.0, 1.0, qfac])
        spacing = np.array(pixdim[1:4], dtype=float)
        origin = np.array([qx, qy, qz], dtype=float)
    else:  # NIfTI "method 1": no transform, just voxel sizes (nibabel centres it instead)
        direction = np.eye(3)
        spacing = np.array(pixdim[1:4], dtype=float)
        origin = np.zeros(3)
    spacing = np.where(spacing == 0, 1.0, spacing) * to_mm
    return spacing, np.asarray(origin) * to_mm, direction


def _data_offset(hdr: dict[str, Any], path: Path) -> int:
    """Where the voxels start: ``vox_offset``, at least past the header and extension flag.

    (nibabel moves a lower ``vox_offset`` of a single file up to that minimum, too.)
    """
    vox_offset = float(hdr["vox_offset"])
    if not (np.isfinite(vox_offset) and 0 <= vox_offset < 2**48):
        raise InputError(f"{path}: the NIfTI vox_offset {vox_offset:g} is invalid")
    return max(int(vox_offset), hdr["size"] + 4)


def _scaled(hdr: dict[str, Any]) -> bool:
    """Whether the voxels are to be scaled (``scl_slope`` finite, not 0, and not identity)."""
    slope, inter = float(hdr["scl_slope"]), float(hdr["scl_inter"])
    return bool(np.isfinite(slope) and slope != 0 and (slope != 1 or inter != 0))


def _open(path: Path) -> BinaryIO:
    """The file as a binary stream, decompressed when its name ends in .gz."""
    if path.name.lower().endswith(".gz"):
        return gzip.open(path, "rb")  # type: ignore[return-value]
    return path.open("rb")


def read_nifti(path: Path, *, peak: Peak = READING) -> Raw:
    """NIfTI .nii/.nii.gz: geometry from sform, else qform, else pixdim; voxels from vox_offset,
    once the header shows that the run ``peak`` describes fits in memory.

    Raises:
        InputError: for a file that is not a single-file NIfTI, not 3D with one component,
            of a refused type, or whose data is truncated.
    """
    with _open(path) as f:
        hdr = _parse_header(f.read(540), path)
        dims = _dims(hdr, path)
        dtype = _dtype(hdr, path)
        offset = _data_offset(hdr, path)
        count = dims[0] * dims[1] * dims[2]
        if not path.name.lower().endswith(".gz"):  # refuse before allocating the volume
            check_data_size(path, offset, count, dtype)
        reading = reading_bytes(dtype, scaled=_scaled(hdr))
        check_fits_memory(path, count, dtype, peak, reading=reading)
        f.seek(offset)
        flat = read_voxels(f, dtype, count, path)
    spacing, origin, direction = _transform(hdr, path)
    return Raw(_volume(flat, dims, hdr), spacing, origin, direction, "RAS")


def _volume(flat: np.ndarray, dims: tuple[int, int, int], hdr: dict[str, Any]) -> np.ndarray:
    """A volume's voxels as an [i, j, k] array, scaled by ``scl_slope`` where the header says."""
    data = fortran_volume(flat, dims)
    if _scaled(hdr):
        slope, inter = float(hdr["scl_slope"]), float(hdr["scl_inter"])
        data = data * slope + (inter if np.isfinite(inter) else 0.0)
    return data


# --------------------------------------------------------------------------- 4D: time series

#: NIfTI's time units (``xyzt_units & 0x38``) in seconds; 32, 40, 48 (Hz, ppm, rad/s) are not.
_NIFTI_TIME_UNITS = {8: (1.0, "s"), 16: (1e-3, "ms"), 24: (1e-6, "us")}


@dataclass(frozen=True)
class NiftiTime:
    """A NIfTI file's fourth dimension: its volumes (``dim[4]``) and the step between them."""

    count: int
    #: Seconds between volumes (``pixdim[4]`` in the header's time unit), or None where the
    #: header gives no positive step in a time unit.
    step: float | None
    #: How the step was read, for the note line (``pixdim[4] = 500 ms``).
    said: str


def _time_dims(hdr: dict[str, Any], path: Path) -> tuple[int, int, int, int]:
    """The voxel counts along i, j, k and the number of volumes (dim[4]; dim[5] up must be 1),
    refusing multi-component and empty images."""
    sizes = _sizes(hdr, path)
    if any(n > 1 for n in sizes[4:]):
        raise InputError(f"{path}: voxels have several components; a label field needs one")
    if any(n < 1 for n in sizes[:4]):
        raise InputError(f"{path}: NIfTI dims {sizes[:4]} are empty")
    return sizes[0], sizes[1], sizes[2], sizes[3]


def nifti_time(path: Path) -> NiftiTime:
    """The fourth dimension of a NIfTI file, from its header alone (a 3D file has 1 volume).

    Raises:
        InputError: for a file that is not a single-file NIfTI, or multi-component.
    """
    with _open(path) as f:
        hdr = _parse_header(f.read(540), path)
    count = _time_dims(hdr, path)[3]
    step, bits = float(hdr["pixdim"][4]), int(hdr["xyzt_units"]) & 0x38
    if bits not in _NIFTI_TIME_UNITS:
        what = "no time unit" if bits == 0 else f"time unit code {bits} (not a time)"
        return NiftiTime(count, None, f"xyzt_units gives {what}")
    scale, unit = _NIFTI_TIME_UNITS[bits]
    if not (np.isfinite(step) and step > 0):
        return NiftiTime(count, None, f"pixdim[4] = {step:g} {unit}, not a time step")
    return NiftiTime(count, step * scale, f"pixdim[4] = {step:g} {unit}")


def read_nifti_volumes(path: Path, *, peak: Peak = READING) -> Iterator[Raw]:
    """The volumes of a 4D NIfTI file one at a time, read in order through its stream (gzip
    too): memory holds one volume, against which the run ``peak`` describes is checked before
    the first is read.

    Raises:
        InputError: as :func:`read_nifti`, and when the data ends before the last volume.
    """
    with _open(path) as f:
        hdr = _parse_header(f.read(540), path)
        *dims, count = _time_dims(hdr, path)
        dtype = _dtype(hdr, path)
        offset = _data_offset(hdr, path)
        voxels = dims[0] * dims[1] * dims[2]
        if not path.name.lower().endswith(".gz"):
            check_data_size(path, offset, voxels * count, dtype)
        reading = reading_bytes(dtype, scaled=_scaled(hdr))
        claim = "each of its time points holds"
        check_fits_memory(path, voxels, dtype, peak, reading=reading, claim=claim)
        spacing, origin, direction = _transform(hdr, path)
        f.seek(offset)
        for _ in range(count):  # no name holds a volume while the next one is read
            yield Raw(_volume(read_voxels(f, dtype, voxels, path), tuple(dims), hdr),
                      spacing, origin, direction, "RAS")  # fmt: skip

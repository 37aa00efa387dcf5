"""MetaImage (``.mha`` with the data attached, ``.mhd`` with a detached data file).

The geometry is parsed from the text header here: ``vtkMetaImageReader`` reads
``TransformMatrix`` as a row-major matrix, but ITK writes the direction of index axis 0 first
(the matrix column-major), so VTK's matrix is transposed. VTK (MetaIO) reads the voxels, raw or
zlib-compressed; it returns garbage with no error code for truncated files, so data sizes are
checked against the file first.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._common import READING, WIDE_INTEGERS, Peak, Raw, check_fits_memory, floats, reading_bytes

#: The voxel types MetaIO reads, as numpy types (in the machine's byte order, as MetaIO
#: gives them).
_MET_TYPES = {
    "MET_CHAR": np.dtype("i1"),
    "MET_UCHAR": np.dtype("u1"),
    "MET_SHORT": np.dtype("i2"),
    "MET_USHORT": np.dtype("u2"),
    "MET_INT": np.dtype("i4"),
    "MET_UINT": np.dtype("u4"),
    "MET_LONG": np.dtype("i4"),
    "MET_ULONG": np.dtype("u4"),
    "MET_FLOAT": np.dtype("f4"),
    "MET_DOUBLE": np.dtype("f8"),
}
_MET_64BIT = ("MET_LONG_LONG", "MET_ULONG_LONG")
_ORIENTATION_CODE = re.compile(r"^(?=.*[RL])(?=.*[AP])(?=.*[SI])[RLAPSI]{3}$")


def _read_metaimage_header(path: Path) -> tuple[dict[str, str], int]:
    """The MetaImage header as {key: value} and the byte offset where local data starts."""
    with path.open("rb") as f:
        head = f.read(1 << 20)
    match = re.search(rb"^[ \t]*ElementDataFile[ \t]*=[^\r\n]*(\r\n|\n|\r|$)", head, re.M)
    if match is None:
        raise InputError(f"{path}: not a MetaImage file (no ElementDataFile line in its header)")
    header: dict[str, str] = {}
    for line in head[: match.end()].decode("latin-1").splitlines():
        key, sep, value = line.partition("=")
        if sep:
            header[key.strip()] = value.strip()
    return header, match.end()


def read_metaimage(path: Path, *, peak: Peak = READING) -> Raw:
    """MetaImage .mha/.mhd: geometry from the text header, voxels via VTK's MetaIO once the
    header shows that the run ``peak`` describes fits in memory.

    Raises:
        InputError: for a file that is not MetaImage, not a 3D single-channel image of a
            supported type, or whose data is missing or truncated.
    """
    header, data_offset = _read_metaimage_header(path)
    if header.get("ObjectType", "Image").lower() != "image":
        raise InputError(f"{path}: MetaImage ObjectType is {header['ObjectType']!r}, not Image")
    try:
        ndims = int(header["NDims"])
    except (KeyError, ValueError):
        raise InputError(f"{path}: MetaImage header has no valid NDims") from None
    if ndims != 3:
        raise InputError(f"{path}: the image is {ndims}D; a 3D label field is needed")
    dims_f = floats(header.get("DimSize", ""), 3, "DimSize", path)
    dims = tuple(int(v) for v in dims_f)
    if any(n < 1 for n in dims):
        raise InputError(f"{path}: MetaImage DimSize {dims} is empty")
    channels = int(header.get("ElementNumberOfChannels", "1"))
    if channels != 1:
        raise InputError(f"{path}: voxels have {channels} components; a label field needs one")
    etype = header.get("ElementType", "")
    if etype in _MET_64BIT:
        raise InputError(f"{path}: {etype} {WIDE_INTEGERS}")
    if etype not in _MET_TYPES:
        raise InputError(f"{path}: MetaImage ElementType {etype!r} is not a supported voxel type")
    dtype = _MET_TYPES[etype]
    _check_metaimage_size(path, header, data_offset, dims, dtype.itemsize)

    spacing = floats(header.get("ElementSpacing", "1 1 1"), 3, "ElementSpacing", path)
    origin_text = next(
        (header[k] for k in ("Offset", "Position", "Origin") if k in header), "0 0 0"
    )
    origin = floats(origin_text, 3, "Offset", path)
    matrix_text = next(
        (header[k] for k in ("TransformMatrix", "Rotation", "Orientation") if k in header),
        "1 0 0 0 1 0 0 0 1",
    )
    # ITK writes the direction of index axis n as numbers 3n..3n+2: these are columns.
    direction = np.array(floats(matrix_text, 9, "TransformMatrix", path)).reshape(3, 3).T
    # ITK's physical space is always LPS; a valid orientation code marks an ITK-style writer,
    # while "???" or no code (e.g. VTK's writer) says nothing about the patient axes.
    code = header.get("AnatomicalOrientation", "").upper()
    space = "LPS" if _ORIENTATION_CODE.match(code) else "unknown"

    voxels = math.prod(int(n) for n in dims)
    check_fits_memory(path, voxels, dtype, peak, reading=reading_bytes(dtype))
    from .vtk_io import metaimage_voxels  # VTK is loaded only when a file is read

    data = metaimage_voxels(path, dims)  # type: ignore[arg-type]
    return Raw(data, spacing, origin, direction, space)


def _check_metaimage_size(
    path: Path, header: dict[str, str], data_offset: int, dims: tuple[int, ...], esize: int
) -> None:
    """Refuse missing or truncated binary data before MetaIO reads garbage without an error."""
    data_file = header.get("ElementDataFile", "")
    if header.get("BinaryData", "True").lower() not in ("true", "1", "yes"):
        return
    if data_file.upper() == "LOCAL":
        source, available = path, path.stat().st_size - data_offset
    elif data_file.upper().startswith("LIST") or "%" in data_file or " " in data_file:
        return  # slice lists and patterns: left to MetaIO (errors still caught after reading)
    else:
        source = path.parent / data_file
        if not source.is_file():
            raise InputError(f"{path}: its data file {data_file!r} is missing")
        available = source.stat().st_size
        skip = int(header.get("HeaderSize", "0"))
        if skip > 0:
            available -= skip
    compressed = header.get("CompressedData", "False").lower() in ("true", "1", "yes")
    if compressed:
        needed = int(header.get("CompressedDataSize", "0") or 0)
    else:
        needed = dims[0] * dims[1] * dims[2] * esize
    if available < needed:
        raise InputError(
            f"{path}: the voxel data is truncated ({available} of {needed} bytes in {source.name})"
        )

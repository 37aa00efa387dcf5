"""Read 3D label fields (MetaImage, NRRD, NIfTI, VTK XML image data) into a :class:`LabelField`.

Voxel data comes from VTK's readers where they read it correctly; the geometry (origin, spacing,
direction) is always parsed from the file header here, because VTK's readers drop or misread
direction matrices. What each VTK reader gets wrong and what this module does about it:

* ``vtkMetaImageReader`` reads ``TransformMatrix`` as a row-major matrix, but ITK writes the
  direction of index axis 0 first (the matrix column-major), so VTK's matrix is transposed. It
  also returns garbage with no error code for truncated files. Geometry is parsed here; data
  sizes are checked against the file before VTK reads it.
* ``vtkNrrdReader`` takes the fastest axis of a 3D NRRD as vector components, ignores
  ``space directions``, misreads ``ascii`` data and refuses ``bzip2``. NRRD is read entirely
  here (raw, gzip, bzip2 and ascii encodings; attached or detached data).
* ``vtkNIFTIImageReader`` reverses the slice order (k) when qfac is -1, even if the sform is
  the transform in use. The slice order is reversed back (a view, no copy).
* ``vtkXMLImageDataReader`` reads the data and the ``Direction`` attribute correctly; the
  geometry is still parsed here, folding a non-zero ``WholeExtent`` start into the origin.

World coordinates are the file's own physical coordinates in mm (NIfTI units are converted to
mm); no LPS/RAS conversion is made: ``LabelField.space`` says which one the file uses.
"""

from __future__ import annotations

import bz2
import gzip
import re
import struct
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkLogger, vtkObject, vtkOutputWindow, vtkStringOutputWindow
from vtkmodules.vtkIOImage import vtkMetaImageReader, vtkNIFTIImageReader
from vtkmodules.vtkIOXML import vtkXMLImageDataReader

from .errors import InputError
from .labelfield import LabelField, Segment

__all__ = ["SUFFIXES", "read_label_field"]

#: File name endings this module reads (matched case-insensitively).
SUFFIXES = (".mha", ".mhd", ".nrrd", ".seg.nrrd", ".nii", ".nii.gz", ".vti")

_INT32_MAX = 2**31 - 1


@dataclass
class _Raw:
    """What a format reader hands back: voxel data [i, j, k] and geometry, not yet validated."""

    data: np.ndarray
    spacing: Any
    origin: Any
    direction: Any
    space: str = "unknown"
    segments: dict[int, Segment] = field(default_factory=dict)


def read_label_field(path: str | Path) -> LabelField:
    """Read a 3D integer label field and its index-to-world geometry from ``path``.

    Supported: MetaImage (``.mha``, ``.mhd``), NRRD (``.nrrd``, 3D Slicer ``.seg.nrrd`` with
    its segment names and colours), NIfTI-1/2 (``.nii``, ``.nii.gz``) and VTK XML image data
    (``.vti``). Float files are accepted when every value is an integer and are cast to the
    smallest integer type that holds them.

    Raises:
        InputError: one line naming the file, when it is missing, of an unknown type,
            unreadable or truncated, not 3D, multi-component, non-integer, of a 64-bit type
            (or uint32 above 2**31 - 1), or when every voxel is background (0).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    name = path.name.lower()
    if name.endswith((".mha", ".mhd")):
        reader = _read_metaimage
    elif name.endswith(".nrrd"):
        reader = _read_nrrd
    elif name.endswith((".nii", ".nii.gz")):
        reader = _read_nifti
    elif name.endswith(".vti"):
        reader = _read_vti
    else:
        raise InputError(
            f"{path}: unknown label field type (expected one of {', '.join(SUFFIXES)})"
        )
    try:
        raw = reader(path)
    except InputError:
        raise
    except MemoryError:
        raise InputError(
            f"{path}: the volume its header describes does not fit in memory"
        ) from None
    except (OSError, EOFError, ValueError, IndexError, struct.error, zlib.error) as exc:
        raise InputError(f"{path}: cannot read the file ({exc})") from exc
    labels = _as_labels(raw.data, path)
    spacing, origin, direction = _geometry(raw.spacing, raw.origin, raw.direction, path)
    return LabelField(
        labels=labels,
        spacing=spacing,
        origin=origin,
        direction=direction,
        space=raw.space,
        source=path,
        segments=raw.segments,
    )


# --------------------------------------------------------------------------- common checks


def _as_labels(data: np.ndarray, path: Path) -> np.ndarray:
    """Validate voxel values and return them as an integer array of at most 32 bits."""
    if data.ndim != 3 or data.size == 0:
        raise InputError(f"{path}: the voxel data is empty or not 3D")
    if not data.dtype.isnative:
        data = data.byteswap().view(data.dtype.newbyteorder("="))
    kind = data.dtype.kind
    if kind == "b":
        data = data.view(np.uint8)
        kind = "u"
    if kind in "iu":
        if data.dtype.itemsize > 4:
            raise InputError(
                f"{path}: {data.dtype} voxels are not supported (use an integer type of at "
                "most 32 bits)"
            )
        if data.dtype == np.uint32 and int(data.max()) > _INT32_MAX:
            raise InputError(f"{path}: uint32 label values above {_INT32_MAX} are not supported")
    elif kind == "f":
        data = _float_to_int(data, path)
    else:
        raise InputError(f"{path}: {data.dtype} voxels are not label values")
    if not data.any():
        raise InputError(f"{path}: every voxel is background (0): no labels to convert")
    return data


def _float_to_int(data: np.ndarray, path: Path) -> np.ndarray:
    """Cast a float array whose values are all integers to the smallest fitting integer type."""
    if not np.array_equal(data, np.rint(data)):
        raise InputError(
            f"{path}: the voxels hold non-integer values ({data.dtype}): not a label field"
        )
    lo, hi = float(data.min()), float(data.max())
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < -(2**31) or hi > _INT32_MAX:
        raise InputError(f"{path}: label values outside the 32-bit integer range")
    choices = (np.uint8, np.uint16, np.int32) if lo >= 0 else (np.int8, np.int16, np.int32)
    for dtype in choices:
        info = np.iinfo(dtype)
        if info.min <= lo and hi <= info.max:
            return data.astype(dtype, order="K")
    raise AssertionError("unreachable")  # pragma: no cover


def _geometry(
    spacing: Any, origin: Any, direction: Any, path: Path
) -> tuple[tuple[float, float, float], tuple[float, float, float], np.ndarray]:
    """Normalise geometry: positive spacing (signs folded into direction), finite values."""
    s = np.asarray(spacing, dtype=float).reshape(3)
    o = np.asarray(origin, dtype=float).reshape(3)
    d = np.array(direction, dtype=float).reshape(3, 3)
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        raise InputError(f"{path}: the header's geometry holds non-finite numbers")
    if np.any(s == 0):
        raise InputError(f"{path}: a voxel spacing is 0")
    d = d * np.sign(s)[None, :]
    s = np.abs(s)
    if abs(np.linalg.det(d)) < 1e-6:
        raise InputError(f"{path}: the direction matrix is singular")
    return (
        (float(s[0]), float(s[1]), float(s[2])),
        (float(o[0]), float(o[1]), float(o[2])),
        d,
    )


def _floats(text: str, count: int, what: str, path: Path) -> list[float]:
    """Parse exactly ``count`` numbers from a whitespace-separated header value."""
    parts = text.replace(",", " ").split()
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise InputError(f"{path}: the header's {what} is not numeric: {text.strip()!r}") from None
    if len(values) != count:
        raise InputError(f"{path}: the header's {what} needs {count} numbers, got {len(values)}")
    return values


# --------------------------------------------------------------------------- VTK plumbing


@contextmanager
def _captured_vtk_errors() -> Iterator[vtkStringOutputWindow]:
    """Route VTK's error output into a string (nothing on stderr) for the duration."""
    window = vtkStringOutputWindow()
    previous_window = vtkOutputWindow.GetInstance()
    previous_display = vtkObject.GetGlobalWarningDisplay()
    previous_verbosity = vtkLogger.GetCurrentVerbosityCutoff()
    vtkOutputWindow.SetInstance(window)
    vtkObject.GlobalWarningDisplayOn()
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    try:
        yield window
    finally:
        vtkOutputWindow.SetInstance(previous_window)
        vtkObject.SetGlobalWarningDisplay(previous_display)
        vtkLogger.SetStderrVerbosity(vtkLogger.ConvertToVerbosity(previous_verbosity))


def _vtk_error(window: vtkStringOutputWindow) -> str | None:
    """The first error message VTK wrote into ``window``, without its source-location noise."""
    text = window.GetOutput() or ""
    if "ERROR" not in text:
        return None
    for line in text.splitlines():
        match = re.match(r"\s*vtk\w+ \(0x[0-9a-fA-F]+\): (.+)", line)
        if match:
            return match.group(1).strip()
    return text.strip().splitlines()[0]


def _run_vtk_reader(reader: Any, path: Path) -> Any:
    """Run a VTK image reader on ``path`` and return its output image, refusing on any error."""
    reader.SetFileName(str(path))
    with _captured_vtk_errors() as window:
        reader.Update()
    message = _vtk_error(window)
    if message is None and reader.GetErrorCode():
        message = f"VTK error code {reader.GetErrorCode()}"
    if message is not None:
        raise InputError(f"{path}: cannot read the voxel data ({message})")
    return reader.GetOutput()


def _vtk_voxels(image: Any, path: Path, dims: tuple[int, int, int] | None = None) -> np.ndarray:
    """The point scalars of a VTK image as a zero-copy [i, j, k] view (keeps VTK's array alive).

    ``dims`` are the voxel counts the header promises; the scalars must match them exactly.
    """
    if dims is None:
        dims = tuple(int(n) for n in image.GetDimensions())  # type: ignore[assignment]
    scalars = image.GetPointData().GetScalars() if image is not None else None
    if scalars is None:
        raise InputError(f"{path}: the file holds no voxel data")
    if scalars.GetNumberOfComponents() != 1:
        raise InputError(
            f"{path}: voxels have {scalars.GetNumberOfComponents()} components; a label "
            "field needs one"
        )
    nx, ny, nz = dims
    if scalars.GetNumberOfTuples() != nx * ny * nz:
        raise InputError(
            f"{path}: expected {nx * ny * nz} voxels ({nx}x{ny}x{nz}), VTK read "
            f"{scalars.GetNumberOfTuples()}: the file is damaged or truncated"
        )
    # The numpy array's base chain holds a memoryview of the vtkDataArray, keeping it alive.
    return vtk_to_numpy(scalars).reshape((nz, ny, nx)).transpose(2, 1, 0)


# --------------------------------------------------------------------------- MetaImage

_MET_SIZES = {
    "MET_CHAR": 1,
    "MET_UCHAR": 1,
    "MET_SHORT": 2,
    "MET_USHORT": 2,
    "MET_INT": 4,
    "MET_UINT": 4,
    "MET_LONG": 4,
    "MET_ULONG": 4,
    "MET_FLOAT": 4,
    "MET_DOUBLE": 8,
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


def _read_metaimage(path: Path) -> _Raw:
    """MetaImage .mha/.mhd: geometry from the text header, voxels via vtkMetaImageReader."""
    header, data_offset = _read_metaimage_header(path)
    if header.get("ObjectType", "Image").lower() != "image":
        raise InputError(f"{path}: MetaImage ObjectType is {header['ObjectType']!r}, not Image")
    try:
        ndims = int(header["NDims"])
    except (KeyError, ValueError):
        raise InputError(f"{path}: MetaImage header has no valid NDims") from None
    if ndims != 3:
        raise InputError(f"{path}: the image is {ndims}D; a 3D label field is needed")
    dims_f = _floats(header.get("DimSize", ""), 3, "DimSize", path)
    dims = tuple(int(v) for v in dims_f)
    if any(n < 1 for n in dims):
        raise InputError(f"{path}: MetaImage DimSize {dims} is empty")
    channels = int(header.get("ElementNumberOfChannels", "1"))
    if channels != 1:
        raise InputError(f"{path}: voxels have {channels} components; a label field needs one")
    etype = header.get("ElementType", "")
    if etype in _MET_64BIT:
        raise InputError(
            f"{path}: {etype} voxels are not supported (use an integer type of at most 32 bits)"
        )
    if etype not in _MET_SIZES:
        raise InputError(f"{path}: MetaImage ElementType {etype!r} is not a supported voxel type")
    _check_metaimage_size(path, header, data_offset, dims, _MET_SIZES[etype])

    spacing = _floats(header.get("ElementSpacing", "1 1 1"), 3, "ElementSpacing", path)
    origin_text = next(
        (header[k] for k in ("Offset", "Position", "Origin") if k in header), "0 0 0"
    )
    origin = _floats(origin_text, 3, "Offset", path)
    matrix_text = next(
        (header[k] for k in ("TransformMatrix", "Rotation", "Orientation") if k in header),
        "1 0 0 0 1 0 0 0 1",
    )
    # ITK writes the direction of index axis n as numbers 3n..3n+2: these are columns.
    direction = np.array(_floats(matrix_text, 9, "TransformMatrix", path)).reshape(3, 3).T
    # ITK's physical space is always LPS; a valid orientation code marks an ITK-style writer,
    # while "???" or no code (e.g. VTK's writer) says nothing about the patient axes.
    code = header.get("AnatomicalOrientation", "").upper()
    space = "LPS" if _ORIENTATION_CODE.match(code) else "unknown"

    image = _run_vtk_reader(vtkMetaImageReader(), path)
    data = _vtk_voxels(image, path, dims)  # type: ignore[arg-type]
    return _Raw(data, spacing, origin, direction, space)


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


# --------------------------------------------------------------------------- NRRD

_NRRD_TYPES = {
    **dict.fromkeys(("signed char", "int8", "int8_t"), "i1"),
    **dict.fromkeys(("uchar", "unsigned char", "uint8", "uint8_t"), "u1"),
    **dict.fromkeys(
        ("short", "short int", "signed short", "signed short int", "int16", "int16_t"), "i2"
    ),
    **dict.fromkeys(("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"), "u2"),
    **dict.fromkeys(("int", "signed int", "int32", "int32_t"), "i4"),
    **dict.fromkeys(("uint", "unsigned int", "uint32", "uint32_t"), "u4"),
    **dict.fromkeys(
        (
            "longlong",
            "long long",
            "long long int",
            "signed long long",
            "signed long long int",
            "int64",
            "int64_t",
        ),
        "i8",
    ),
    **dict.fromkeys(
        ("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"),
        "u8",
    ),
    "float": "f4",
    "double": "f8",
}
_NRRD_SPACES = {
    "right-anterior-superior": "RAS",
    "ras": "RAS",
    "left-posterior-superior": "LPS",
    "lps": "LPS",
}
_NRRD_NONSPATIAL_KINDS = {
    "list",
    "point",
    "vector",
    "covariant-vector",
    "normal",
    "stub",
    "scalar",
    "complex",
    "2-vector",
    "3-color",
    "rgb-color",
    "hsv-color",
    "xyz-color",
    "4-color",
    "rgba-color",
    "3-vector",
    "3-gradient",
    "3-normal",
    "4-vector",
    "quaternion",
    "2d-symmetric-matrix",
    "2d-masked-symmetric-matrix",
    "2d-matrix",
    "2d-masked-matrix",
    "3d-symmetric-matrix",
    "3d-masked-symmetric-matrix",
    "3d-matrix",
    "3d-masked-matrix",
}
_SEGMENT_KEY = re.compile(r"^Segment(\d+)_(Name|Color|LabelValue|Layer)$")


def _read_nrrd_header(path: Path) -> tuple[dict[str, str], dict[str, str], int]:
    """NRRD fields {name: value}, key/value pairs {key: value}, and the attached data offset."""
    fields: dict[str, str] = {}
    pairs: dict[str, str] = {}
    with path.open("rb") as f:
        magic = f.readline(64)
        if not magic.startswith(b"NRRD000"):
            raise InputError(f"{path}: not a NRRD file (no NRRD000x magic line)")
        while True:
            raw = f.readline(1 << 16)
            if raw in (b"", b"\n", b"\r\n"):
                break
            line = raw.decode("utf-8", errors="replace").rstrip("\r\n")
            if line.startswith("#"):
                continue
            field_at, pair_at = line.find(": "), line.find(":=")
            if pair_at >= 0 and (field_at < 0 or pair_at < field_at):
                pairs[line[:pair_at]] = line[pair_at + 2 :]
            elif field_at >= 0:
                fields[line[:field_at].strip().lower()] = line[field_at + 2 :].strip()
            else:
                raise InputError(f"{path}: malformed NRRD header line {line[:60]!r}")
        offset = f.tell()
    return fields, pairs, offset


def _nrrd_vectors(text: str, path: Path) -> list[list[float] | None]:
    """Parse ``space directions``: one "(x,y,z)" vector or ``none`` per axis."""
    out: list[list[float] | None] = []
    for token in re.findall(r"\([^)]*\)|none", text):
        out.append(None if token == "none" else _floats(token[1:-1], 3, "space direction", path))
    return out


def _read_nrrd(path: Path) -> _Raw:
    """NRRD / .seg.nrrd: header and data both read here (vtkNrrdReader misreads axes)."""
    fields, pairs, offset = _read_nrrd_header(path)
    try:
        ndim = int(fields["dimension"])
        sizes = [int(v) for v in fields["sizes"].split()]
        type_name = fields["type"].lower()
        encoding = fields["encoding"].lower()
    except (KeyError, ValueError) as exc:
        raise InputError(f"{path}: NRRD header lacks or garbles a required field ({exc})") from None
    if len(sizes) != ndim or any(n < 1 for n in sizes):
        raise InputError(f"{path}: NRRD sizes {sizes} do not match dimension {ndim}")
    if type_name not in _NRRD_TYPES:
        raise InputError(f"{path}: NRRD type {type_name!r} is not a supported voxel type")
    dtype = np.dtype(_NRRD_TYPES[type_name])
    if dtype.kind in "iu" and dtype.itemsize > 4:
        raise InputError(
            f"{path}: {type_name} voxels are not supported (use an integer type of at most 32 bits)"
        )
    if ndim < 3:
        raise InputError(f"{path}: the image is {ndim}D; a 3D label field is needed")
    segments, layers = _nrrd_segments(pairs)
    spatial, extra = _nrrd_axes(fields, sizes, path)
    extra_size = int(np.prod([sizes[a] for a in extra])) if extra else 1
    if extra_size > 1:
        kinds = fields.get("kinds", "").lower().split()
        if segments or len(layers) > 1:
            raise InputError(
                f"{path}: segmentation with {extra_size} layers (overlapping segments) is not "
                "supported; export it from 3D Slicer as a single-layer labelmap"
            )
        if any(a < len(kinds) and kinds[a] == "time" for a in extra):
            raise InputError(f"{path}: the image is {ndim}D; a 3D label field is needed")
        raise InputError(f"{path}: voxels have {extra_size} components; a label field needs one")
    if len(layers) > 1:
        raise InputError(
            f"{path}: segments lie in {len(layers)} layers (overlapping segments), which is "
            "not supported; export it from 3D Slicer as a single-layer labelmap"
        )

    if dtype.itemsize > 1 and fields.get("endian", "little").lower() == "big":
        dtype = dtype.newbyteorder(">")
    count = int(np.prod(sizes))
    flat = _read_nrrd_data(path, fields, offset, encoding, dtype, count)
    data = flat.reshape(sizes[::-1]).transpose(tuple(range(ndim))[::-1])
    if extra:  # singleton non-spatial axes
        data = np.squeeze(data, axis=tuple(extra))
    spacing, origin, direction = _nrrd_geometry(fields, spatial, path)
    space = _NRRD_SPACES.get(fields.get("space", "").lower(), "unknown")
    return _Raw(data, spacing, origin, direction, space, segments)


def _nrrd_axes(fields: dict[str, str], sizes: list[int], path: Path) -> tuple[list[int], list[int]]:
    """Split the axes into the 3 spatial ones and the others (which must be singletons)."""
    ndim = len(sizes)
    kinds = fields.get("kinds", "").lower().split()
    if "space directions" in fields:
        vectors = _nrrd_vectors(fields["space directions"], path)
        if len(vectors) != ndim:
            raise InputError(f"{path}: NRRD space directions do not give one entry per axis")
        spatial = [a for a, v in enumerate(vectors) if v is not None]
    elif len(kinds) == ndim:
        spatial = [a for a, k in enumerate(kinds) if k not in _NRRD_NONSPATIAL_KINDS | {"none"}]
    else:
        spatial = list(range(ndim))
    if len(spatial) > 3:
        if any(sizes[a] > 1 for a in spatial[3:]):
            raise InputError(f"{path}: the image is {len(spatial)}D; a 3D label field is needed")
        spatial = spatial[:3]
    if len(spatial) < 3:
        raise InputError(f"{path}: the image has {len(spatial)} spatial axes; 3 are needed")
    return spatial, [a for a in range(ndim) if a not in spatial]


def _nrrd_geometry(
    fields: dict[str, str], spatial: list[int], path: Path
) -> tuple[list[float], list[float], np.ndarray]:
    """Spacing, origin and direction of the spatial axes, as the NRRD header writes them."""
    if "space directions" in fields:
        vectors = _nrrd_vectors(fields["space directions"], path)
        matrix = np.array([vectors[a] for a in spatial], dtype=float).T
        spacing = np.linalg.norm(matrix, axis=0)
        if np.any(spacing == 0):
            raise InputError(f"{path}: a NRRD space direction is the zero vector")
        direction = matrix / spacing
    else:
        spacing = np.ones(3)
        if "spacings" in fields:
            values = [float(v) for v in fields["spacings"].split()]
            picked = np.array([values[a] for a in spatial], dtype=float)
            spacing = np.where(np.isfinite(picked), picked, 1.0)
        direction = np.eye(3)
    origin = np.zeros(3)
    if "space origin" in fields:
        origin = np.array(_floats(fields["space origin"].strip("() "), 3, "space origin", path))
    elif "axis mins" in fields:
        mins = np.array([float(v) for v in fields["axis mins"].split()])[spatial]
        origin = np.where(np.isfinite(mins), mins, 0.0)
    return list(spacing), list(origin), direction


def _read_nrrd_data(
    path: Path, fields: dict[str, str], offset: int, encoding: str, dtype: np.dtype, count: int
) -> np.ndarray:
    """Read ``count`` voxels of NRRD data (attached or in one detached file), flat."""
    data_file = fields.get("data file", fields.get("datafile"))
    if data_file is None:
        source, start = path, offset
    else:
        if data_file.upper().startswith("LIST") or len(data_file.split()) > 1:
            raise InputError(f"{path}: NRRD data split over several files is not supported")
        source = path.parent / data_file
        if not source.is_file():
            raise InputError(f"{path}: its data file {data_file!r} is missing")
        start = 0
    line_skip = int(fields.get("line skip", fields.get("lineskip", "0")))
    byte_skip = int(fields.get("byte skip", fields.get("byteskip", "0")))
    nbytes = count * dtype.itemsize
    with source.open("rb") as f:
        f.seek(start)
        for _ in range(line_skip):
            f.readline()
        if encoding == "raw":
            if byte_skip == -1:
                f.seek(-nbytes, 2)
            else:
                f.seek(byte_skip, 1)
            flat = np.fromfile(f, dtype=dtype, count=count)
            if flat.size != count:
                raise InputError(
                    f"{path}: the voxel data is truncated ({flat.size} of {count} voxels)"
                )
            return flat
        if encoding in ("gzip", "gz", "bzip2", "bz2"):
            out = np.empty(count, dtype=dtype)
            stream: Any = (
                gzip.GzipFile(fileobj=f, mode="rb")
                if encoding.startswith("g")
                else bz2.BZ2File(f, mode="rb")
            )
            with stream:
                if byte_skip > 0:
                    stream.read(byte_skip)
                view = memoryview(out.view(np.uint8))
                got = 0
                while got < nbytes:
                    n = stream.readinto(view[got:])
                    if not n:
                        break
                    got += n
            if got != nbytes:
                raise InputError(f"{path}: the voxel data is truncated ({got} of {nbytes} bytes)")
            return out
        if encoding in ("ascii", "text", "txt"):
            values = np.array(f.read().split()[:count], dtype=np.float64)
            if values.size != count:
                raise InputError(
                    f"{path}: the voxel data is truncated ({values.size} of {count} voxels)"
                )
            if dtype.kind in "iu":
                if not np.array_equal(values, np.rint(values)):
                    raise InputError(f"{path}: ascii voxel values are not integers ({dtype})")
                return values.astype(dtype.newbyteorder("="))
            return values
    raise InputError(f"{path}: NRRD encoding {encoding!r} is not supported")


def _nrrd_segments(pairs: dict[str, str]) -> tuple[dict[int, Segment], set[str]]:
    """3D Slicer segment names/colours keyed by label value, and the set of layers used."""
    found: dict[int, dict[str, str]] = {}
    for key, value in pairs.items():
        match = _SEGMENT_KEY.match(key)
        if match:
            found.setdefault(int(match.group(1)), {})[match.group(2)] = value.strip()
    segments: dict[int, Segment] = {}
    layers = {info.get("Layer", "0") for info in found.values()}
    for index in sorted(found):
        info = found[index]
        try:
            label = int(info["LabelValue"]) if "LabelValue" in info else None
        except ValueError:
            label = None
        if label is None:
            if len(found) != 1:
                continue
            label = 1  # pre-layer Slicer files store each segment as a 0/1 mask
        color: tuple[float, float, float] | None = None
        try:
            rgb = [float(v) for v in info.get("Color", "").split()]
            if len(rgb) == 3 and all(0.0 <= c <= 1.0 for c in rgb):
                color = (rgb[0], rgb[1], rgb[2])
        except ValueError:
            pass
        segments[label] = Segment(info.get("Name", f"Segment_{index}"), color)
    return segments, layers


# --------------------------------------------------------------------------- NIfTI

# NIfTI-1 and NIfTI-2 header fields: (struct format, offset).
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
    1024: "int64 voxels are not supported (use an integer type of at most 32 bits)",
    1280: "uint64 voxels are not supported (use an integer type of at most 32 bits)",
    128: "voxels have 3 components (RGB); a label field needs one",
    2304: "voxels have 4 components (RGBA); a label field needs one",
}
_NIFTI_UNITS_TO_MM = {0: 1.0, 1: 1000.0, 2: 1.0, 3: 0.001}


def _read_nifti_header(path: Path) -> dict[str, Any]:
    """Parse the NIfTI-1 or NIfTI-2 header (either byte order) into a dict of fields."""
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rb") as f:
        head = f.read(540)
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
                hdr["version"] = version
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


def _read_nifti(path: Path) -> _Raw:
    """NIfTI .nii/.nii.gz: geometry from sform, else qform, else pixdim; voxels via VTK."""
    hdr = _read_nifti_header(path)
    dim = hdr["dim"]
    ndim = int(dim[0])
    if not 1 <= ndim <= 7:
        raise InputError(f"{path}: NIfTI dim[0] = {ndim} is invalid")
    sizes = [int(dim[n]) if n <= ndim else 1 for n in range(1, 8)]
    if sizes[3] > 1:
        raise InputError(
            f"{path}: the image is 4D ({sizes[3]} volumes); a 3D label field is needed"
        )
    if any(n > 1 for n in sizes[4:]):
        raise InputError(f"{path}: voxels have several components; a label field needs one")
    if any(n < 1 for n in sizes[:3]):
        raise InputError(f"{path}: NIfTI dims {sizes[:3]} are empty")
    datatype = int(hdr["datatype"])
    if datatype in _NIFTI_REFUSED:
        raise InputError(f"{path}: {_NIFTI_REFUSED[datatype]}")
    if datatype not in _NIFTI_TYPES:
        raise InputError(f"{path}: NIfTI datatype {datatype} is not a supported voxel type")
    _check_nifti_size(path, hdr, sizes[:3], np.dtype(_NIFTI_TYPES[datatype]).itemsize)

    pixdim = hdr["pixdim"]
    to_mm = _NIFTI_UNITS_TO_MM.get(int(hdr["xyzt_units"]) & 7, 1.0)
    if hdr["sform_code"] > 0:
        srow = np.array(hdr["srow"], dtype=float).reshape(3, 4)
        matrix = srow[:, :3]
        spacing = np.linalg.norm(matrix, axis=0)
        if np.any(spacing == 0):
            raise InputError(f"{path}: the NIfTI sform has a zero column")
        direction = matrix / spacing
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
    origin = np.asarray(origin) * to_mm

    reader = vtkNIFTIImageReader()
    image = _run_vtk_reader(reader, path)
    data = _vtk_voxels(image, path, (sizes[0], sizes[1], sizes[2]))
    if reader.GetQFac() < 0:  # VTK reverses the slices when qfac = -1: undo it (a view)
        data = data[:, :, ::-1]
    slope, inter = float(hdr["scl_slope"]), float(hdr["scl_inter"])
    if np.isfinite(slope) and slope != 0 and (slope != 1 or inter != 0):
        data = data * slope + (inter if np.isfinite(inter) else 0.0)
    return _Raw(data, spacing, origin, direction, "RAS")


def _check_nifti_size(path: Path, hdr: dict[str, Any], dims: list[int], esize: int) -> None:
    """Refuse a truncated uncompressed .nii before VTK reads it (gzip is checked by VTK)."""
    if path.name.lower().endswith(".gz"):
        return
    needed = int(hdr["vox_offset"]) + dims[0] * dims[1] * dims[2] * esize
    available = path.stat().st_size
    if available < needed:
        raise InputError(f"{path}: the voxel data is truncated ({available} of {needed} bytes)")


# --------------------------------------------------------------------------- VTK XML image data


def _read_vti(path: Path) -> _Raw:
    """VTK XML image data .vti: geometry from the ImageData element, voxels via VTK."""
    with path.open("rb") as f:
        head = f.read(1 << 16).decode("latin-1")
    file_match = re.search(r"<VTKFile\b[^>]*\btype\s*=\s*\"(\w+)\"", head)
    element = re.search(r"<ImageData\b([^>]*)>", head)
    if file_match is None or file_match.group(1) != "ImageData" or element is None:
        raise InputError(f"{path}: not a VTK XML image data file (no <ImageData> element)")
    attrs = dict(re.findall(r"(\w+)\s*=\s*\"([^\"]*)\"", element.group(1)))
    extent = [int(v) for v in _floats(attrs.get("WholeExtent", ""), 6, "WholeExtent", path)]
    origin = np.array(_floats(attrs.get("Origin", "0 0 0"), 3, "Origin", path))
    spacing = np.array(_floats(attrs.get("Spacing", "1 1 1"), 3, "Spacing", path))
    # vtkImageData writes its direction matrix row-major; its columns are the index axes.
    direction = np.array(
        _floats(attrs.get("Direction", "1 0 0 0 1 0 0 0 1"), 9, "Direction", path)
    ).reshape(3, 3)
    dims = (extent[1] - extent[0] + 1, extent[3] - extent[2] + 1, extent[5] - extent[4] + 1)
    if any(n < 1 for n in dims):
        raise InputError(f"{path}: VTI WholeExtent {extent} is empty")
    # Index 0 of the array is extent index (x0, y0, z0): fold the start into the origin.
    origin = origin + direction @ (spacing * np.array(extent[0::2], dtype=float))

    reader = vtkXMLImageDataReader()
    image = _run_vtk_reader(reader, path)
    point_data = image.GetPointData()
    if point_data.GetScalars() is None:
        if point_data.GetNumberOfArrays() == 1:
            point_data.SetActiveScalars(point_data.GetArrayName(0))
        elif point_data.GetNumberOfArrays() > 1:
            raise InputError(
                f"{path}: {point_data.GetNumberOfArrays()} point arrays and none marked as "
                "scalars: cannot tell which holds the labels"
            )
        else:
            raise InputError(f"{path}: no point data (voxel values) in the file")
    data = _vtk_voxels(image, path, dims)
    return _Raw(data, spacing, origin, direction, "unknown")

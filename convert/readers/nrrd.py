"""NRRD (``.nrrd``, 3D Slicer's ``.seg.nrrd`` with segment names and colours), read here entirely.

``vtkNrrdReader`` takes the fastest axis of a 3D NRRD as vector components, ignores
``space directions``, misreads ``ascii`` data and refuses ``bzip2``, so header and data are both
read here: raw, gzip, bzip2 and ascii encodings, attached or detached data.
"""

from __future__ import annotations

import bz2
import gzip
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..labelfield import Segment
from ._common import (
    READING,
    WIDE_INTEGERS,
    Peak,
    Raw,
    check_fits_memory,
    floats,
    read_voxels,
    reading_bytes,
    spacing_and_direction,
)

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
        out.append(None if token == "none" else floats(token[1:-1], 3, "space direction", path))
    return out


def read_nrrd(path: Path, *, peak: Peak = READING) -> Raw:
    """NRRD / .seg.nrrd: header and data both read here (vtkNrrdReader misreads axes);
    refused before its data is read when the run ``peak`` describes does not fit in memory.

    Raises:
        InputError: for a file that is not NRRD, lacks required fields, is not 3D with one
            component, holds overlapping Slicer segments, or whose data is truncated.
    """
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
        raise InputError(f"{path}: {type_name} {WIDE_INTEGERS}")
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
    count = math.prod(sizes)  # a Python int: a damaged header's sizes do not wrap around
    text = encoding in ("ascii", "text", "txt")
    check_fits_memory(path, count, dtype, peak, reading=reading_bytes(dtype, text=text))
    flat = _read_nrrd_data(path, fields, offset, encoding, dtype, count)
    data = flat.reshape(sizes[::-1]).transpose(tuple(range(ndim))[::-1])
    if extra:  # singleton non-spatial axes
        data = np.squeeze(data, axis=tuple(extra))
    spacing, origin, direction = _nrrd_geometry(fields, spatial, path)
    space = _NRRD_SPACES.get(fields.get("space", "").lower(), "unknown")
    return Raw(data, spacing, origin, direction, space, segments)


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
        zero = "a NRRD space direction is the zero vector"
        spacing, direction = spacing_and_direction(matrix, path, zero)
    else:
        spacing = np.ones(3)
        if "spacings" in fields:
            values = [float(v) for v in fields["spacings"].split()]
            picked = np.array([values[a] for a in spatial], dtype=float)
            spacing = np.where(np.isfinite(picked), picked, 1.0)
        direction = np.eye(3)
    origin = np.zeros(3)
    if "space origin" in fields:
        origin = np.array(floats(fields["space origin"].strip("() "), 3, "space origin", path))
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
            stream: Any = (
                gzip.GzipFile(fileobj=f, mode="rb")
                if encoding.startswith("g")
                else bz2.BZ2File(f, mode="rb")
            )
            with stream:
                if byte_skip > 0:
                    stream.read(byte_skip)
                return read_voxels(stream, dtype, count, path)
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

"""What every reader shares: the raw result, header-number parsing, exact-size data reads and
the checks that turn voxel values and geometry into a valid :class:`LabelField`."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..errors import InputError
from ..labelfield import Segment

INT32_MAX = 2**31 - 1
#: The largest label value: uint32's (BrainGlobe atlases store ids up to 614454277 and beyond).
LABEL_MAX = 2**32 - 1
#: The refusal for integer types wider than the 32 bits the converter handles.
WIDE_INTEGERS = "voxels are not supported (use an integer type of at most 32 bits)"


@dataclass
class Raw:
    """What a format reader hands back: voxel data [i, j, k] and geometry, not yet validated."""

    data: np.ndarray
    spacing: Any
    origin: Any
    direction: Any
    space: str = "unknown"
    segments: dict[int, Segment] = field(default_factory=dict)
    #: Lines the reader wants said (which pyramid level it chose, ...).
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- header parsing


def floats(text: str, count: int, what: str, path: Path) -> list[float]:
    """Parse exactly ``count`` numbers from a whitespace- or comma-separated header value."""
    parts = text.replace(",", " ").split()
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise InputError(f"{path}: the header's {what} is not numeric: {text.strip()!r}") from None
    if len(values) != count:
        raise InputError(f"{path}: the header's {what} needs {count} numbers, got {len(values)}")
    return values


def read_voxels(stream: BinaryIO, dtype: np.dtype, count: int, path: Path) -> np.ndarray:
    """Read exactly ``count`` voxels of ``dtype`` from a (possibly compressed) binary stream.

    Raises:
        InputError: when the stream ends before ``count`` voxels.
    """
    out = np.empty(count, dtype=dtype)
    nbytes = out.nbytes
    view = memoryview(out.view(np.uint8))
    got = 0
    while got < nbytes:
        n = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not n:
            break
        got += n
    if got != nbytes:
        raise InputError(f"{path}: the voxel data is truncated ({got} of {nbytes} bytes)")
    return out


def check_data_size(path: Path, offset: int, count: int, dtype: np.dtype) -> None:
    """Refuse an uncompressed file too short to hold ``count`` voxels of ``dtype`` from byte
    ``offset`` on, before the volume is allocated (:func:`read_voxels` finds out only after)."""
    needed, available = offset + count * dtype.itemsize, path.stat().st_size
    if available < needed:
        raise InputError(f"{path}: the voxel data is truncated ({available} of {needed} bytes)")


def fortran_volume(flat: np.ndarray, dims: tuple[int, int, int]) -> np.ndarray:
    """A flat buffer whose first index runs fastest, as a zero-copy [i, j, k] array."""
    nx, ny, nz = dims
    return flat.reshape((nz, ny, nx)).transpose(2, 1, 0)


# --------------------------------------------------------------------------- validation


def as_labels(data: np.ndarray, path: Path) -> np.ndarray:
    """Validate voxel values and return them as an integer array of at most 32 bits.

    Every uint32 value is a label (0 .. 2**32 - 1); 64-bit integer types are refused.
    """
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
            raise InputError(f"{path}: {data.dtype} {WIDE_INTEGERS}")
    elif kind == "f":
        data = float_to_int(data, path)
    else:
        raise InputError(f"{path}: {data.dtype} voxels are not label values")
    if not data.any():
        raise InputError(f"{path}: every voxel is background (0): no labels to convert")
    return data


def float_to_int(data: np.ndarray, path: Path) -> np.ndarray:
    """Cast a float array whose values are all integers to the smallest fitting integer type."""
    if not np.array_equal(data, np.rint(data)):
        raise InputError(
            f"{path}: the voxels hold non-integer values ({data.dtype}): not a label field"
        )
    lo, hi = float(data.min()), float(data.max())
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < -(2**31) or hi > INT32_MAX:
        raise InputError(f"{path}: label values outside the 32-bit integer range")
    choices = (np.uint8, np.uint16, np.int32) if lo >= 0 else (np.int8, np.int16, np.int32)
    for dtype in choices:
        info = np.iinfo(dtype)
        if info.min <= lo and hi <= info.max:
            return data.astype(dtype, order="K")
    raise AssertionError("unreachable")  # pragma: no cover


def spacing_and_direction(
    matrix: np.ndarray, path: Path, zero_column: str
) -> tuple[np.ndarray, np.ndarray]:
    """A 3x3 index-to-world matrix as the voxel spacing (its column lengths) and the direction
    cosines (its columns made unit); InputError ``{path}: {zero_column}`` for a zero column."""
    if not np.all(np.isfinite(matrix)):
        raise InputError(f"{path}: the header's geometry holds non-finite numbers")
    spacing = np.linalg.norm(matrix, axis=0)
    if np.any(spacing == 0):
        raise InputError(f"{path}: {zero_column}")
    return spacing, matrix / spacing


#: Voxel spacings (mm) a header may give: 1 nm to 1 km; beyond, the header is damaged (and
#: OpenVDB refuses the nearly singular transform).
MIN_SPACING_MM = 1e-6
MAX_SPACING_MM = 1e6
MAX_ORIGIN_MM = 1e9


def available_memory() -> int:
    """Bytes of memory this machine can give now (Linux: MemAvailable; else the physical
    memory; 0 where unknown)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def check_fits_memory(path: Path, voxels: int, item_bytes: int) -> None:
    """Refuse, before reading, a volume whose voxels alone (the header's claim) exceed the
    memory available: one line with the figures and what to do, instead of an allocation
    that fails deep in a library or gets the process killed."""
    needed = voxels * item_bytes
    free = available_memory()
    if free and needed > free:
        raise InputError(
            f"{path}: its header claims {voxels:,} voxels ({needed / 1e9:.3g} GB), more than "
            f"the {free / 1e9:.3g} GB of memory available: a damaged header, or a volume to "
            "convert on a larger machine or as OME-Zarr (read chunk by chunk)"
        )


def geometry(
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
    if np.any(np.abs(s) < MIN_SPACING_MM) or np.any(np.abs(s) > MAX_SPACING_MM):
        raise InputError(
            f"{path}: a voxel spacing of {np.abs(s).min():.3g} or {np.abs(s).max():.3g} mm is "
            f"outside {MIN_SPACING_MM:g}..{MAX_SPACING_MM:g} mm (a damaged header?)"
        )
    if np.any(np.abs(o) > MAX_ORIGIN_MM):
        raise InputError(f"{path}: an origin of {np.abs(o).max():.3g} mm (a damaged header?)")
    d = d * np.sign(s)[None, :]
    s = np.abs(s)
    if abs(np.linalg.det(d)) < 1e-6:
        raise InputError(f"{path}: the direction matrix is singular")
    return (
        (float(s[0]), float(s[1]), float(s[2])),
        (float(o[0]), float(o[1]), float(o[2])),
        d,
    )

"""What every reader shares: the raw result, header-number parsing, exact-size data reads and
the checks that turn voxel values and geometry into a valid :class:`LabelField`."""

from __future__ import annotations

import os
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..errors import ArgumentError, InputError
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
    #: The atlas's hemisphere map [i, j, k] (BrainGlobe: 1 left, 2 right), "symmetric" (split
    #: at the array's left-right midline), or None (unknown).
    hemispheres: Any = None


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


#: The most bytes :func:`read_voxels` asks a stream for at once.
READ_STEP = 1 << 22


def read_voxels(stream: BinaryIO, dtype: np.dtype, count: int, path: Path) -> np.ndarray:
    """Read exactly ``count`` voxels of ``dtype`` from a (possibly compressed) binary stream,
    :data:`READ_STEP` bytes at a time (a gzip stream asked for more reads it into a
    temporary bytes object first: the volume twice).

    Raises:
        InputError: when the stream ends before ``count`` voxels.
    """
    out = np.empty(count, dtype=dtype)
    nbytes = out.nbytes
    view = memoryview(out.view(np.uint8))
    got = 0
    while got < nbytes:
        n = stream.readinto(view[got : got + READ_STEP])  # type: ignore[attr-defined]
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


def as_labels(data: np.ndarray, path: Path, *, background_ok: bool = False) -> np.ndarray:
    """Validate voxel values and return them as an integer array of at most 32 bits.

    Every uint32 value is a label (0 .. 2**32 - 1); 64-bit integer types are refused, and so
    is a field of background (0) alone unless ``background_ok`` (a time point of a series).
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
    if not background_ok and not data.any():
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


#: Bytes of memory to take as available instead of what the machine says (a whole number):
#: for tests that fake a small machine, in this process or a child, and for runs that must
#: keep within less than the machine has (a share of a node). Unset or empty: the machine's;
#: 0: unknown, nothing refused.
AVAILABLE_MEMORY_ENV = "LABEL_VOLUMES_AVAILABLE_MEMORY_BYTES"


def available_memory() -> int:
    """Bytes of memory this machine can give now: ``$LABEL_VOLUMES_AVAILABLE_MEMORY_BYTES``
    where set (:data:`AVAILABLE_MEMORY_ENV`), else Linux's MemAvailable, else the physical
    memory; 0 where unknown.

    Raises:
        ArgumentError: for an environment value that is not a whole number of bytes.
    """
    text = os.environ.get(AVAILABLE_MEMORY_ENV, "").strip()
    if text:
        try:
            return max(0, int(text))
        except ValueError:
            raise ArgumentError(
                f"${AVAILABLE_MEMORY_ENV}={text!r} is not a whole number of bytes"
            ) from None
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


def reading_bytes(dtype: np.dtype, *, scaled: bool = False, text: bool = False) -> float:
    """Bytes per voxel a reader and :func:`as_labels` hold at once for voxels stored as
    ``dtype``, measured with ``ru_maxrss`` on 256^3 files (above the imports): the array
    itself (uint16 raw and VTK reads: 2.0-2.3 B; gzip streams add a :data:`READ_STEP` buffer
    of up to 16 MB); with a byte-swapped copy
    where the file's byte order is not the machine's (MGH int32: 8.0 B); with
    :func:`float_to_int`'s ``np.rint`` copy and its comparison's booleans for float voxels
    (NIfTI float32: 9.0 B); a NIfTI scaled by ``scl_slope`` (its float64 values and their
    ``np.rint``: int16, 17 B); NRRD ``ascii`` text split into Python objects (37.6 B)."""
    item = float(dtype.itemsize)
    if text:
        return 36.0
    if scaled:
        return item + 15.0
    held = item
    if not dtype.isnative and dtype.itemsize > 1:
        held += item
    if dtype.kind == "f":
        held += item + 1.0
    return held


@dataclass(frozen=True)
class Peak:
    """How much memory a run holds at its peak beside its label array (the voxels x their
    bytes), measured for each kind of run where it is defined (``pipeline.conversion_peak``,
    ``mesh.export.MESH_PEAK``): ``per_voxel`` bytes for every voxel, ``per_labelled`` for
    every non-zero one (the header cannot tell how many: 0 until the voxels are read) and
    ``wide_copy`` for every voxel of 4-byte unsigned labels (VTK's surface nets are given an
    int64 copy)."""

    #: What the run does, for the message: ``converting it``, ``meshing it``.
    doing: str = "reading it"
    per_voxel: float = 0.0
    per_labelled: float = 0.0
    wide_copy: float = 0.0
    #: What lowers the run's peak when the volume itself fits (options of its command only).
    advice: str = ""
    #: A second part of the run, made once this one is done (``convert --meshes``).
    then: Peak | None = None

    def estimate(self, voxels: int, dtype: np.dtype, labelled: int = 0) -> int:
        """The run's peak in bytes for ``voxels`` of ``dtype``, ``labelled`` of them non-zero
        (of its parts', the larger)."""
        per_voxel = dtype.itemsize + self.per_voxel
        if dtype.kind == "u" and dtype.itemsize == 4:
            per_voxel += self.wide_copy
        own = int(voxels * per_voxel + labelled * self.per_labelled)
        return max(own, self.then.estimate(voxels, dtype, labelled)) if self.then else own


#: Reading alone (``label-volumes info``, the readers called directly).
READING = Peak()
#: What to do when a volume read whole into memory is too large for the machine.
WHOLE_VOLUME_ADVICE = "convert it to OME-Zarr (read chunk by chunk), or use a larger machine"


def check_fits_memory(
    path: Path,
    voxels: int,
    dtype: np.dtype,
    peak: Peak = READING,
    *,
    reading: float | None = None,
    claim: str = "its header claims",
    advice: str = WHOLE_VOLUME_ADVICE,
) -> None:
    """Refuse, before reading, a volume whose header claims more voxels of ``dtype`` (as
    stored) than the memory available holds for the run ``peak`` describes (its labelled
    voxels not known yet: :func:`check_run_fits` counts them once read): one line with the
    file, the estimate and the memory available in GB and what to do (``advice``), instead of
    an allocation that fails deep in a library or gets the process killed.

    ``reading`` is the bytes per voxel the reader holds at once (:func:`reading_bytes`;
    default: the voxels alone); ``claim`` says where the voxel count comes from.

    Raises:
        InputError: when the estimate exceeds :func:`available_memory`.
    """
    dtype = np.dtype(dtype)
    stored = voxels * dtype.itemsize
    held = max(stored, int(voxels * (reading if reading is not None else dtype.itemsize)))
    needed = max(held, peak.estimate(voxels, dtype))
    free = available_memory()
    if free and needed > free:
        damaged = " (or its header is damaged)" if stored > free else ""
        raise InputError(
            f"{path}: {claim} {voxels:,} voxels ({stored / 1e9:.3g} GB); "
            f"{peak.doing} needs about {needed / 1e9:.3g} GB of memory, more than the "
            f"{free / 1e9:.3g} GB available: {advice}{damaged}"
        )


def check_run_fits(
    path: Path, labels: np.ndarray, peak: Peak, wanted: Collection[int] | None = None
) -> None:
    """Refuse, once the voxels are read and before the run's heavy work, a run whose peak
    exceeds the memory available now plus the label array already held: ``peak`` with the
    voxels it works on counted (the non-zero ones, or those of the ``wanted`` labels), in one
    line as :func:`check_fits_memory`, with the run's own advice first.

    Raises:
        InputError: when it does not fit.
    """
    free = available_memory()
    if not free:
        return
    labelled = _count_labelled(labels, wanted)
    needed = peak.estimate(int(labels.size), labels.dtype, labelled)
    free += labels.nbytes  # already held: the run needs the rest
    if needed > free:
        which = "labelled" if wanted is None else "of the labels asked for"
        advice = f"{peak.advice}, or {WHOLE_VOLUME_ADVICE}" if peak.advice else WHOLE_VOLUME_ADVICE
        raise InputError(
            f"{path}: {peak.doing} needs about {needed / 1e9:.3g} GB of memory ({labelled:,} "
            f"of its {labels.size:,} voxels {which}), more than the {free / 1e9:.3g} GB "
            f"available: {advice}"
        )


def _count_labelled(labels: np.ndarray, wanted: Collection[int] | None) -> int:
    """The non-zero voxels, or those of the ``wanted`` labels (counted a few million voxels
    at a time: no copy of the volume)."""
    if wanted is None:
        return int(np.count_nonzero(labels))
    keep = np.array(sorted(wanted), dtype=np.int64)
    step = max(1, (1 << 22) // max(1, labels.shape[0] * labels.shape[1]))
    return sum(
        int(np.count_nonzero(np.isin(labels[:, :, k : k + step], keep)))
        for k in range(0, labels.shape[2], step)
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

"""Where a label field over time comes from, read one time point at a time.

Three kinds of source are series (:func:`open_series`; anything else is a 3D label field):

- a 4D NIfTI file (``dim[4]`` volumes; ``dim[5]`` and up 1), read volume by volume through its
  (gzip) stream, its time step ``pixdim[4]`` in the time unit of ``xyzt_units`` (s, ms, us);
- an OME-Zarr label image whose axes hold a t axis of several entries (``tzyx``, ``tczyx``
  with one channel), at the pyramid level chosen as for a 3D image, each time point read chunk
  by chunk; its step is the t axis' scale in its unit;
- a numbered series of 3D files: a glob pattern (``seg_t*.nii.gz``, quoted so that the shell
  leaves it alone) or the files themselves (the shell's expansion of it), in natural order
  (``t2`` before ``t10``), each refused unless its dims, spacing, origin and direction are the
  first file's. 3D files carry no time step: 1 s, unless ``--time-step`` sets one.

``--time-step SECONDS`` overrides the step of any of them; one note line says which step is
used and where it comes from.
"""

from __future__ import annotations

import glob
import math
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import ArgumentError, InputError
from ..labelfield import LabelField
from ..readers import READING, Peak, field_of, format_of, read_label_field, reading
from ..readers.nifti import nifti_time, read_nifti_volumes
from ..readers.omezarr import is_omezarr, omezarr_time, read_omezarr

#: Time points a series may have: file names number them with 4 digits (0000 .. 9999).
MAX_TIME_POINTS = 10_000
#: The step where the source gives none (seconds).
DEFAULT_STEP = 1.0

#: A source as the command line and the API take it: one path (a file, a folder, a pattern)
#: or several files.
Source = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


@dataclass
class TimeSeries:
    """A label field over time: ``count`` time points of one geometry, ``step`` seconds
    apart, read one time point at a time by :meth:`frames`."""

    #: What names the series: the pattern, the 4D file, the OME-Zarr folder.
    source: Path
    #: "NIfTI 4D", "OME-Zarr" or "file series".
    kind: str
    count: int
    step: float
    #: The files it is read from (the source's digest, the output folder's checks).
    files: list[Path]
    #: Reads the time points in order, with the run's memory model (each a LabelField).
    read: Callable[[Peak], Iterator[LabelField]]
    #: Lines to say before converting (the step used and where it comes from).
    notes: list[str] = field(default_factory=list)

    @property
    def times(self) -> list[float]:
        """The time of each time point in seconds, the first at 0."""
        return [float(f"{t * self.step:.12g}") for t in range(self.count)]

    def frames(self, peak: Peak = READING) -> Iterator[LabelField]:
        """The time points in order, each read when asked for: once the caller lets a field
        go, nothing holds it while the next is read."""
        return self.read(peak)


def one_path(source: Source) -> Path:
    """A source that is no series as a path (a list of one file: that file)."""
    if isinstance(source, str | os.PathLike):
        return Path(source)
    (path,) = source  # several files are a series
    return Path(path)


def check_time_step(step: float) -> None:
    """ArgumentError (exit 2) for a ``--time-step`` that is not a positive number of seconds."""
    if not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ArgumentError(f"--time-step {step}: must be a positive number of seconds")


def open_series(
    source: Source,
    *,
    time_step: float | None = None,
    level: int | None = None,
    voxel_size: float | None = None,
) -> TimeSeries | None:
    """The label field over time ``source`` is (see the module's docstring), or None for a 3D
    one; only headers and metadata are read here.

    Raises:
        ArgumentError: for a ``time_step`` that is not a positive number, or given for a 3D
            source; for ``level`` or ``voxel_size`` with a 4D NIfTI.
        InputError: for a pattern matching no label field, a header that cannot be read,
            more than :data:`MAX_TIME_POINTS` time points.
    """
    if time_step is not None:
        check_time_step(time_step)
    if not isinstance(source, str | os.PathLike):
        files = [Path(p) for p in source]
        if not files:
            raise InputError("no label field given")
        if len(files) > 1:
            files.sort(key=natural_key)
            found = _file_series(files, pattern_of(files), level, voxel_size)
            return _with_step(found, None, "3D files give none", time_step)
        source = files[0]
    path = Path(source)
    series, own, said = None, None, ""
    if not path.exists() and glob.has_magic(str(path)):
        series, said = _file_series(expand(path), path, level, voxel_size), "3D files give none"
    elif path.is_file() and getattr(format_of(path), "name", "") == "NIfTI":
        with reading(path):
            time = nifti_time(path)
        if time.count > 1:
            if level is not None or voxel_size is not None:
                raise ArgumentError(
                    f"--level and --voxel-size choose an OME-Zarr pyramid level; {path} is NIfTI"
                )
            series, own, said = _nifti_series(path, time.count), time.step, time.said
    elif path.is_dir() and is_omezarr(path):
        with reading(path):
            zarr_time = omezarr_time(path)
        if zarr_time is not None and zarr_time.count > 1:
            series = _zarr_series(path, zarr_time.axis, zarr_time.count, level, voxel_size)
            own, said = zarr_time.step, zarr_time.said
    if series is None:
        if time_step is not None:
            raise ArgumentError(f"--time-step is for label fields over time; {path} is 3D")
        return None
    return _with_step(series, own, said, time_step)


def _with_step(
    series: TimeSeries, own: float | None, said: str, time_step: float | None
) -> TimeSeries:
    """The series with its step (``--time-step``, else its own, else 1 s) and the line saying
    which, refusing more time points than file names number."""
    if series.count > MAX_TIME_POINTS:
        raise InputError(
            f"{series.source}: {series.count:,} time points; a series has at most "
            f"{MAX_TIME_POINTS:,} (file names number them with 4 digits)"
        )
    if time_step is not None:
        series.step, why = float(time_step), "--time-step"
    elif own is not None:
        series.step, why = own, f"its own: {said}"
    else:
        series.step, why = DEFAULT_STEP, f"the default: {said}; --time-step sets it"
    series.notes.append(
        f"{series.source.name}: {series.kind} of {series.count} time points, "
        f"{series.step:g} s apart ({why})"
    )
    return series


# --------------------------------------------------------------------------- file series


def natural_key(path: str | Path) -> tuple:
    """A sort key putting numbers in numeric order: ``t2`` before ``t10``."""
    parts = re.split(r"(\d+)", str(path))
    return tuple(int(p) if n % 2 else p for n, p in enumerate(parts))


def expand(pattern: Path) -> list[Path]:
    """The label fields a glob pattern matches (files and folders of a known format), in
    natural order; InputError where it matches none."""
    matched = sorted((Path(p) for p in glob.glob(str(pattern))), key=natural_key)
    fields = [p for p in matched if format_of(p) is not None]
    if not fields:
        others = f" ({len(matched)} of other types)" if matched else ""
        raise InputError(f"{pattern}: the pattern matches no label field{others}")
    return fields


def pattern_of(files: list[Path]) -> Path:
    """What names a series given as files: ``folder/prefix*suffix`` of their common name parts
    (``seg_t*.nii.gz``), else the first file."""
    names = [f.name for f in files]
    prefix = _common_start(names).rstrip("0123456789")
    suffix = _common_start([n[::-1] for n in names])[::-1].lstrip("0123456789")
    shortest = min(len(n) for n in names)
    if len({f.parent for f in files}) != 1 or len(prefix) + len(suffix) >= shortest:
        return files[0]
    return files[0].parent / f"{prefix}*{suffix}"


def _common_start(names: list[str]) -> str:
    """The characters every name starts with."""
    first, last = min(names), max(names)
    n = next((k for k, (a, b) in enumerate(zip(first, last, strict=False)) if a != b), None)
    return first if n is None else first[:n]


def _file_series(
    files: list[Path], source: Path, level: int | None, voxel_size: float | None
) -> TimeSeries:
    files = sorted(files, key=natural_key)

    def read(peak: Peak) -> Iterator[LabelField]:
        first: Geometry | None = None
        for file in files:
            field_ = read_label_field(
                file, level=level, voxel_size=voxel_size, peak=peak, background_ok=True
            )
            first = first or Geometry.of(field_)
            first.check(field_, file, files[0])
            yield field_
            del field_  # the caller's alone: let go before the next file is read

    return TimeSeries(source, "file series", len(files), DEFAULT_STEP, files, read)


@dataclass(frozen=True)
class Geometry:
    """The geometry every file of a series shares with the first (as the files give it)."""

    dims: tuple[int, int, int]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    direction: tuple[float, ...]

    @classmethod
    def of(cls, field_: LabelField) -> Geometry:
        """A field's geometry."""
        direction = tuple(float(v) for v in np.asarray(field_.direction, float).ravel())
        return cls(field_.dims, field_.spacing, field_.origin, direction)

    def check(self, field_: LabelField, file: Path, first: Path) -> None:
        """InputError (one line naming ``file`` and what differs) where ``field_`` has
        another geometry: dims exactly; spacing to 1e-6 of itself, origin to 1e-4 of a
        voxel, direction cosines to 1e-6."""
        other = Geometry.of(field_)
        tol = 1e-4 * min(self.spacing)
        differ = [
            ("dims", "x".join(map(str, other.dims)), "x".join(map(str, self.dims)),
             other.dims != self.dims),
            ("spacing", _mm(other.spacing), _mm(self.spacing),
             not np.allclose(other.spacing, self.spacing, rtol=1e-6, atol=0)),
            ("origin", _mm(other.origin), _mm(self.origin),
             not np.allclose(other.origin, self.origin, rtol=0, atol=tol)),
            ("direction", _numbers(other.direction), _numbers(self.direction),
             not np.allclose(other.direction, self.direction, rtol=0, atol=1e-6)),
        ]  # fmt: skip
        found = [f"{what} {theirs} where it has {ours}" for what, theirs, ours, d in differ if d]
        if found:
            raise InputError(
                f"{file}: not the geometry of the series' first file {first.name}: "
                + "; ".join(found)
            )


def _numbers(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


def _mm(values: Sequence[float]) -> str:
    return _numbers(values) + " mm"


# --------------------------------------------------------------------------- 4D NIfTI, OME-Zarr


def _nifti_series(path: Path, count: int) -> TimeSeries:
    def read(peak: Peak) -> Iterator[LabelField]:
        volumes = read_nifti_volumes(path, peak=peak)
        with reading(path):  # a gzip stream damaged half-way: one line naming the file
            for _ in range(count):  # no name holds a volume while the next one is read
                yield field_of(next(volumes), path, background_ok=True)

    return TimeSeries(path, "NIfTI 4D", count, DEFAULT_STEP, [path], read)


def _zarr_series(
    path: Path, axis: int, count: int, level: int | None, voxel_size: float | None
) -> TimeSeries:
    def read(peak: Peak) -> Iterator[LabelField]:
        with reading(path):
            raw = read_omezarr(path, level=level, voxel_size=voxel_size, peak=peak, time_axis=True)
        base = field_of(raw, path)
        chunked = base.labels
        for t in range(count):  # the same chunked array, index t of its t axis
            prefix = tuple(t if n == axis else 0 for n in range(len(chunked.prefix)))
            notes = base.notes if t == 0 else []
            yield replace(base, labels=replace(chunked, prefix=prefix), notes=notes)

    return TimeSeries(path, "OME-Zarr", count, DEFAULT_STEP, [path], read)

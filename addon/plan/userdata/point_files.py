"""Point files read and checked: CSV with a header, NumPy ``.npy`` and ``.npz``.

Columns (names case-insensitive; others are ignored):

- ``x``, ``y``, ``z`` (required): the point in the atlas's world mm, the frame the camera
  options use;
- ``group`` (optional): a name (or number) per point, its legend entry and colour; points
  without one belong to a group named after the file (``cells`` for ``cells.csv``);
- ``color`` or ``colour`` (optional): ``#rrggbb`` per point (empty: the group's colour);
- ``radius`` (optional): the sphere's radius in mm (empty: the job's default).

A CSV file has the names in its first line (comma, tab or semicolon separated; lines starting
with ``#`` before it are skipped). A ``.npy`` file holds a structured array with those fields,
or a plain ``(N, 3)`` array of x, y, z; an ``.npz`` file holds one array per column (``x``,
``y``, ``z``, ...) or an ``xyz`` array ``(N, 3)`` beside the optional ones. Colours in arrays
are ``#rrggbb`` texts or ``(N, 3)`` integers 0..255.

Every problem is one line naming the file and the line (CSV) or row (arrays): InputError,
exit code 1. Files are read once per process while unchanged (:func:`read_point_file`).
"""

from __future__ import annotations

import csv
import functools
import os
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ....convert.errors import InputError
from .palette import parse_hex_color

__all__ = ["POINT_SUFFIXES", "PointFile", "read_point_file"]

POINT_SUFFIXES = (".csv", ".npy", ".npz")
_COLOR_NAMES = ("color", "colour")
_XYZ_NAMES = ("xyz", "points", "positions")
_Where = Callable[[int], str]  # "line 7" / "row 6" of the i-th point


@dataclass(frozen=True)
class PointFile:
    """The points of one file: positions (mm), groups, optional colours and radii."""

    path: Path
    xyz: np.ndarray  # (N, 3) float64, mm
    group_names: tuple[str, ...]  # in order of first appearance
    group_index: np.ndarray  # (N,) int32 into group_names
    colors: np.ndarray | None  # (N, 3) int16 0..255, -1 where the group's colour is wanted
    radius: np.ndarray | None  # (N,) float64 mm, NaN where the default is wanted

    def __len__(self) -> int:
        return len(self.xyz)


def read_point_file(path: Path) -> PointFile:
    """The points of ``path`` (.csv, .npy, .npz), checked; InputError (one line) otherwise."""
    path = Path(path)
    st = input_file(path, "points", "a .csv, .npy or .npz file")
    return _read_cached(str(path), st.st_mtime_ns, st.st_size)


def input_file(path: Path, what: str, kinds: str) -> os.stat_result:
    """The status of the ``what`` file ``path`` (``points``, ``neuron``: the words of its
    errors), a file of ``kinds``; InputError (one line) where it is missing, unreadable or a
    folder."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise InputError(f"{what} file not found: {path}") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} file {path}: {exc.strerror or exc}") from None
    if not path.is_file():
        raise InputError(f"{what} file {path} is a folder, not {kinds}")
    return st


@functools.lru_cache(maxsize=16)
def _read_cached(path: str, mtime_ns: int, size: int) -> PointFile:
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in POINT_SUFFIXES:
        raise InputError(f"{p.name}: points must be a .csv, .npy or .npz file")
    try:
        if suffix == ".csv":
            columns, where = _csv_columns(p)
        else:
            columns, where = _array_columns(p, suffix)
    except OSError as exc:
        raise InputError(f"cannot read points file {p}: {exc.strerror or exc}") from None
    return _point_file(p, columns, where)


# --- reading ----------------------------------------------------------------------------------


def _csv_columns(path: Path) -> tuple[dict[str, list[str]], _Where]:
    """The CSV's columns by (lower-case) name, and the file line of each row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path.name}: not a text (CSV) file") from None
    lines = text.splitlines()
    first = next((n for n, line in enumerate(lines) if line.strip() and
                  not line.lstrip().startswith("#")), None)  # fmt: skip
    if first is None:
        raise InputError(f"{path.name}: empty: a CSV of points needs a header line x,y,z")
    header = lines[first]
    delimiter = next((d for d in (",", "\t", ";") if d in header), ",")
    names = [n.strip().lower() for n in next(csv.reader([header], delimiter=delimiter))]
    rows = list(csv.reader(lines[first + 1 :], delimiter=delimiter))
    numbers = range(first + 2, first + 2 + len(rows))  # each row's line in the file
    if not all(len(row) == len(names) for row in rows):  # blank lines, or a row too short
        kept = [(n, row) for n, row in zip(numbers, rows, strict=True) if "".join(row).strip()]
        for n, row in kept:
            if len(row) != len(names):
                raise InputError(f"{path.name} line {n}: {len(row)} values, the header names "
                                 f"{len(names)}")  # fmt: skip
        numbers = [n for n, _ in kept]  # type: ignore[assignment]
        rows = [row for _, row in kept]
    values = list(zip(*rows, strict=True)) if rows else [()] * len(names)
    columns = {name: column for name, column in zip(names, values, strict=True) if name}
    return columns, lambda i: f"line {numbers[i]}"


def _array_columns(path: Path, suffix: str) -> tuple[dict[str, np.ndarray], _Where]:
    """The columns of a .npy or .npz file by (lower-case) name, and each row's name."""
    try:
        loaded = np.load(path, allow_pickle=False)
        if hasattr(loaded, "files"):  # an .npz archive (whatever the suffix): one array a key
            with loaded:
                columns = {k.lower(): loaded[k] for k in loaded.files}
        elif loaded.dtype.names:
            columns = {k.lower(): loaded[k] for k in loaded.dtype.names}
        else:
            columns = {"xyz": loaded}
    except (ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path.name}: not a NumPy {suffix} file of points ({exc})") from None
    for name in _XYZ_NAMES:
        if name in columns and not {"x", "y", "z"} <= set(columns):
            xyz = columns.pop(name)
            if xyz.ndim != 2 or xyz.shape[1] != 3:
                raise InputError(
                    f"{path.name}: {name} must be an (N, 3) array of x, y, z, got shape {xyz.shape}"
                )
            columns.update(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2])
    return columns, lambda i: f"row {i}"


# --- checking ---------------------------------------------------------------------------------


def _point_file(path: Path, columns: dict, where: _Where) -> PointFile:
    missing = [c for c in "xyz" if c not in columns]
    if missing:
        found = ", ".join(sorted(columns)) or "none"
        raise InputError(
            f"{path.name}: no {', '.join(missing)} column{'s' if len(missing) > 1 else ''} "
            f"(points need x, y, z in mm; found: {found})"
        )
    lengths = {len(np.atleast_1d(v)) if isinstance(v, np.ndarray) else len(v)
               for v in columns.values()}  # fmt: skip
    if len(lengths) > 1:
        raise InputError(f"{path.name}: its columns have different lengths {sorted(lengths)}")
    xyz = np.stack([_numbers(path, columns[c], c, where) for c in "xyz"], axis=1)
    if not len(xyz):
        raise InputError(f"{path.name}: no points (a header or arrays without rows)")
    names, index = _groups(path, columns.get("group"), len(xyz))
    color_key = next((k for k in _COLOR_NAMES if k in columns), None)
    colors = _colors(path, columns[color_key], where) if color_key else None
    radius = None
    if "radius" in columns:
        radius = _numbers(path, columns["radius"], "radius", where, empty_ok=True)
        bad = np.flatnonzero(radius <= 0)
        if bad.size:
            raise InputError(f"{path.name} {where(int(bad[0]))}: radius must be > 0 mm, got "
                             f"{radius[bad[0]]:g}")  # fmt: skip
    for a in (xyz, index, colors, radius):
        if a is not None:
            a.flags.writeable = False  # shared by the cache
    return PointFile(path, xyz, names, index, colors, radius)


def _numbers(
    path: Path, values: object, name: str, where: _Where, *, empty_ok: bool = False
) -> np.ndarray:
    """A column as finite float64 (NaN for empty cells where ``empty_ok``)."""
    try:  # texts parsed by numpy at C speed; on a bad or empty one, one by one below
        a = np.asarray(values, np.float64) if isinstance(values, tuple) else np.asarray(values)
    except ValueError:
        a = np.asarray(values)
    if a.ndim != 1:
        raise InputError(f"{path.name}: {name} must be one number per point, got shape {a.shape}")
    if a.dtype.kind in "biuf":
        out = a.astype(np.float64)
    else:
        out = np.empty(len(a), np.float64)
        for i, v in enumerate(a.tolist()):
            text = v.decode() if isinstance(v, bytes) else str(v)
            if not text.strip() and empty_ok:
                out[i] = np.nan
                continue
            try:
                out[i] = float(text)
            except ValueError:
                shown = text.strip() or "(empty)"
                raise InputError(
                    f"{path.name} {where(i)}: {name} {shown!r} is not a number"
                ) from None
    bad = np.flatnonzero(~np.isfinite(out) & ~(empty_ok & np.isnan(out)))
    if bad.size:
        raise InputError(f"{path.name} {where(int(bad[0]))}: {name} {out[bad[0]]} is not finite")
    return out


def _groups(path: Path, values: object | None, n: int) -> tuple[tuple[str, ...], np.ndarray]:
    """The group names in order of first appearance and each point's index into them;
    points without a group are in the one named after the file."""
    if values is None:
        return (path.stem,), np.zeros(n, np.int32)
    a = np.asarray(values)
    if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
        a = a.astype(np.int64)
    texts = [(v.decode() if isinstance(v, bytes) else str(v)).strip() or path.stem
             for v in a.tolist()]  # fmt: skip
    unique, first, inverse = np.unique(np.asarray(texts), return_index=True, return_inverse=True)
    order = np.argsort(first)  # the names in order of first appearance
    rank = np.empty(len(order), np.int32)
    rank[order] = np.arange(len(order), dtype=np.int32)
    return tuple(str(u) for u in unique[order]), rank[inverse.ravel()]


def _colors(path: Path, values: object, where: _Where) -> np.ndarray:
    """Colours as (N, 3) int16 0..255, -1 where empty."""
    a = np.asarray(values)
    if a.ndim == 2 and a.shape[1] == 3 and a.dtype.kind in "iu":
        bad = np.flatnonzero(((a < 0) | (a > 255)).any(axis=1))
        if bad.size:
            raise InputError(f"{path.name} {where(int(bad[0]))}: colour values must be 0..255")
        return a.astype(np.int16)
    if a.ndim != 1:
        raise InputError(f"{path.name}: colours must be #rrggbb texts or (N, 3) values 0..255")
    out = np.full((len(a), 3), -1, np.int16)
    parsed: dict[str, tuple[int, int, int] | None] = {}
    for i, v in enumerate(a.tolist()):
        text = (v.decode() if isinstance(v, bytes) else str(v)).strip()
        if not text:
            continue
        if text not in parsed:
            parsed[text] = parse_hex_color(text)
        rgb = parsed[text]
        if rgb is None:
            raise InputError(f"{path.name} {where(i)}: colour {text!r} is not #rrggbb")
        out[i] = rgb
    return out

"""SWC neuron morphologies read and checked (the NeuroMorpho.org standard).

Each line other than ``#`` comments and blank lines is one sample: ``id type x y z radius
parent``, whitespace separated (columns after the seventh are ignored); ``parent`` is -1 (any
negative number) for a root. Types: 1 soma, 2 axon, 3 (basal) dendrite, 4 apical dendrite,
others undefined or custom. Coordinates and radii are taken times ``scale`` (0.001 for a file
in micrometres, to the atlas's millimetres).

Every problem is one line naming the file and its line: too few columns, a value that is not a
number, an id given twice, a parent id that no line has, a loop of parents, a negative radius
(InputError, exit code 1).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ....convert.errors import InputError
from .point_files import input_file

__all__ = ["COMPARTMENTS", "SOMA", "Neuron", "read_swc"]

SOMA = 1
#: SWC's standard compartment types by number.
COMPARTMENTS: dict[int, str] = {1: "soma", 2: "axon", 3: "basal dendrite", 4: "apical dendrite"}
_COLUMNS = "id type x y z radius parent"


@dataclass(frozen=True)
class Neuron:
    """One SWC file's samples in file order: types, positions and radii (times the scale),
    and each sample's parent as an index into them (-1 for a root)."""

    path: Path
    types: np.ndarray  # (N,) int64
    xyz: np.ndarray  # (N, 3) float64, mm after the scale
    radius: np.ndarray  # (N,) float64, mm after the scale
    parent: np.ndarray  # (N,) int64 index of the parent sample, -1 for a root

    @property
    def name(self) -> str:
        """The neuron's name: its file's, without the extension."""
        return self.path.stem

    def __len__(self) -> int:
        return len(self.types)


def read_swc(path: Path, scale: float = 1.0) -> Neuron:
    """The neuron in the SWC file ``path``, positions and radii times ``scale``; InputError
    (one line) where the file is missing or malformed."""
    path = Path(path)
    st = input_file(path, "neuron", "an .swc file")
    return _read_cached(str(path), st.st_mtime_ns, st.st_size, float(scale))


@functools.lru_cache(maxsize=32)
def _read_cached(path: str, mtime_ns: int, size: int, scale: float) -> Neuron:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise InputError(f"{p.name}: not a text (SWC) file") from None
    except OSError as exc:
        raise InputError(f"cannot read neuron file {p}: {exc.strerror or exc}") from None
    ids, types, values, parents, lines = _samples(p, text)
    if not ids:
        raise InputError(f"{p.name}: no samples (lines of {_COLUMNS})")
    row = _rows(p, ids, lines)
    parent = np.empty(len(ids), np.int64)
    for n, (pid, sid) in enumerate(zip(parents, ids, strict=True)):
        if pid < 0:
            parent[n] = -1
        elif pid == sid:
            raise InputError(f"{p.name} line {lines[n]}: sample {sid} is its own parent")
        elif pid not in row:
            raise InputError(f"{p.name} line {lines[n]}: parent {pid} of sample {sid} is not "
                             "in the file")  # fmt: skip
        else:
            parent[n] = row[pid]
    _check_no_loops(p, parent, ids, lines)
    a = np.asarray(values, np.float64).reshape(-1, 4)
    bad = np.flatnonzero(a[:, 3] < 0)
    if bad.size:
        raise InputError(f"{p.name} line {lines[bad[0]]}: radius {a[bad[0], 3]:g} is negative")
    out = [np.asarray(types, np.int64), a[:, :3] * scale, a[:, 3] * scale, parent]
    for array in out:
        array.flags.writeable = False  # shared by the cache
    return Neuron(p, *out)


def _samples(
    path: Path, text: str
) -> tuple[list[int], list[int], list[float], list[int], list[int]]:
    """Ids, types, (x, y, z, radius) flattened, parent ids and line numbers of the samples."""
    ids, types, values, parents, lines = [], [], [], [], []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) < 7:
            raise InputError(f"{path.name} line {number}: {len(fields)} values, a sample needs 7 "
                             f"({_COLUMNS})")  # fmt: skip
        try:
            numbers = [float(f) for f in fields[:7]]
        except ValueError:
            word = next(f for f in fields[:7] if not _is_float(f))
            raise InputError(f"{path.name} line {number}: {word!r} is not a number") from None
        if not all(np.isfinite(numbers)):
            raise InputError(f"{path.name} line {number}: values must be finite numbers")
        for k in (0, 1, 6):
            if numbers[k] != int(numbers[k]):
                name = _COLUMNS.split()[k]
                raise InputError(f"{path.name} line {number}: {name} {fields[k]!r} is not a "
                                 "whole number")  # fmt: skip
        ids.append(int(numbers[0]))
        types.append(int(numbers[1]))
        values.extend(numbers[2:6])
        parents.append(int(numbers[6]))
        lines.append(number)
    return ids, types, values, parents, lines


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _rows(path: Path, ids: list[int], lines: list[int]) -> dict[int, int]:
    """Each sample id's row; InputError where an id appears twice."""
    row: dict[int, int] = {}
    for n, sid in enumerate(ids):
        if sid in row:
            raise InputError(f"{path.name} line {lines[n]}: sample id {sid} appears twice "
                             f"(first on line {lines[row[sid]]})")  # fmt: skip
        row[sid] = n
    return row


def _check_no_loops(path: Path, parent: np.ndarray, ids: list[int], lines: list[int]) -> None:
    """InputError where following parents from some sample never reaches a root."""
    reached = parent < 0
    children: dict[int, list[int]] = {}
    for n, p in enumerate(parent.tolist()):
        if p >= 0:
            children.setdefault(p, []).append(n)
    stack = np.flatnonzero(reached).tolist()
    while stack:
        for c in children.get(stack.pop(), ()):
            reached[c] = True
            stack.append(c)
    if not reached.all():
        n = int(np.flatnonzero(~reached)[0])
        raise InputError(f"{path.name} line {lines[n]}: sample {ids[n]} is in a loop of parents "
                         "(no root above it)")  # fmt: skip

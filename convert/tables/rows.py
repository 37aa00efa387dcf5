"""One colour table row at a time: its fields parsed into a :class:`TableEntry`, and the
one-line errors that name the file and line (``"<path>:<line>: <what is wrong>"``).

Shared by every dialect (:mod:`.read` for the seed CSV, Slicer, FreeSurfer and ITK-SNAP,
:mod:`.columns` for name-only tables and BIDS ``dseg.tsv``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..colors import rgb255_to_unit
from ..errors import ColorTableError

__all__ = ["RowParser", "TableEntry", "is_csv_header", "is_number"]


@dataclass
class TableEntry:
    """One row of a colour table: ``color`` is sRGB in 0..1, or None where the table gives
    none (name-only tables: a colour is generated); ``line`` is 1-based in the file;
    ``abbreviation`` is a short name where the table has one (BIDS)."""

    label: int
    name: str
    color: tuple[float, float, float] | None
    line: int
    abbreviation: str | None = None


class RowParser:
    """Per-file parsing state; builds the error messages that name the file and line."""

    def __init__(self, path: Path):
        self.path = path
        self.entries: dict[int, TableEntry] = {}
        self.alphas: list[tuple[int, float]] = []

    def error(self, line: int, what: str) -> ColorTableError:
        """The error for ``line`` of the file (``what`` made one line)."""
        what = " ".join(what.split())  # one line, whatever the input contained
        return ColorTableError(f"{self.path}:{line}: {what}")

    def index(self, text: str, line: int) -> int:
        """A label index: a non-negative integer."""
        t = text.strip()
        if not re.fullmatch(r"[+-]?\d+", t):
            raise self.error(line, f"label index {t!r} is not an integer")
        value = int(t)
        if value < 0:
            raise self.error(line, f"label index {value} is negative")
        return value

    def number(self, text: str, line: int, what: str) -> float:
        """A finite number."""
        t = text.strip()
        try:
            value = float(t)
        except ValueError:
            raise self.error(line, f"{what} {t!r} is not a number") from None
        if not math.isfinite(value):
            raise self.error(line, f"{what} {t!r} is not a finite number")
        return value

    def channels(self, fields: list[str], line: int) -> tuple[float, float, float]:
        """Red, green and blue in 0..255, as sRGB in 0..1."""
        rgb = []
        for text, channel in zip(fields, ("red", "green", "blue"), strict=True):
            value = self.number(text, line, f"{channel} value")
            if not 0.0 <= value <= 255.0:
                raise self.error(line, f"{channel} value {text.strip()} is outside 0..255")
            rgb.append(value)
        return rgb255_to_unit(*rgb)

    def alpha(self, text: str, line: int, high: float) -> float:
        """An alpha value in 0..high (1 or 255)."""
        value = self.number(text, line, "alpha value")
        if not 0.0 <= value <= high:
            limit = "0..1" if high == 1.0 else "0..255"
            raise self.error(line, f"alpha value {text.strip()} is outside {limit}")
        return value

    def name(self, text: str, line: int) -> str:
        """A structure name, unquoted; never empty."""
        name = text.strip()
        if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
            name = name[1:-1].strip()
        if not name:
            raise self.error(line, "the structure name is empty")
        return name

    def add(
        self,
        label: int,
        name: str,
        color: tuple[float, float, float] | None,
        line: int,
        abbreviation: str | None = None,
    ) -> None:
        """Add an entry; a label defined twice is an error naming both lines."""
        previous = self.entries.get(label)
        if previous is not None:
            raise self.error(
                line, f"duplicate label index {label} (first defined on line {previous.line})"
            )
        self.entries[label] = TableEntry(label, name, color, line, abbreviation)


def is_number(text: str) -> bool:
    """Whether ``text`` parses as a float."""
    try:
        float(text)
    except ValueError:
        return False
    return True


_HEADER_WORDS = {"index", "idx", "id", "label", "labels", "value", "name", "r", "g", "b", "a"}


def is_csv_header(fields: list[str]) -> bool:
    """Whether a CSV row is a header (``index,name,r,g,b``): no numbers, column words."""
    cells = [f.strip().strip('"').lower() for f in fields]
    if any(is_number(c) for c in cells):
        return False
    return (cells[0] if cells else "") in _HEADER_WORDS or all(
        re.fullmatch(r"[a-z_ ]*", c) for c in cells
    )

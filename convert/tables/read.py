"""Colour tables: read label-to-name-and-colour tables of several dialects.

Naming and colouring the structures of a volume from a table is :mod:`.structures`.

Dialects (auto-detected by :func:`read_color_table`, reported in ``ColorTable.dialect``):

``seed``
    CSV ``index,name,R,G,B`` or ``index,name,R,G,B,A`` (channels 0..255), optionally with one
    header row such as ``index,name,r,g,b`` and ``#`` comment lines.
``slicer`` / ``freesurfer`` / ``slicer-or-freesurfer``
    Whitespace separated ``index name R G B A`` with ``#`` comments (3D Slicer ``.ctbl``/``.txt``
    colour tables and FreeSurfer ``FreeSurferColorLUT.txt`` parse identically). FreeSurfer is
    recognised by its ``#$Id: FreeSurferColorLUT.txt`` header or by every alpha being 0;
    Slicer by its ``# Color table file`` header, a ``.ctbl`` suffix or opaque (255) alphas.
    Otherwise the dialect is ``slicer-or-freesurfer``.
``itksnap``
    ITK-SNAP label description file: ``IDX -R- -G- -B- -A-- VIS MSH "LABEL"`` with ``#``
    comments; A is a 0..1 opacity, the label is quoted and may contain spaces.
``names`` / ``bids``
    Name-only ``index,name`` tables and BIDS ``*_dseg.tsv`` (:mod:`.columns`): entries may have
    no colour (``TableEntry.color`` None), and get generated ones.

All colours in the result are sRGB in 0..1. Every problem raises :class:`ColorTableError` with
a one-line message ``"<path>:<line>: <what is wrong>"`` (built by :class:`.rows.RowParser`).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ColorTableError
from .columns import is_bids_header, names_separator, parse_bids, parse_names
from .rows import RowParser, TableEntry, is_csv_header, is_number

__all__ = [
    "DIALECTS",
    "ColorTable",
    "TableEntry",
    "read_color_table",
]

DIALECTS = ("seed", "slicer", "freesurfer", "slicer-or-freesurfer", "itksnap", "names", "bids")


@dataclass
class ColorTable:
    """A parsed colour table: its file, detected dialect and entries keyed by label."""

    path: Path
    dialect: str
    entries: dict[int, TableEntry]


# --------------------------------------------------------------------------------------------
# Reading


def _decode(path: Path, data: bytes) -> str:
    if b"\x00" in data:
        line = data.count(b"\n", 0, data.index(b"\x00")) + 1
        raise ColorTableError(f"{path}:{line}: binary data (NUL byte), not a text colour table")
    bom = b"\xef\xbb\xbf"
    body = data[len(bom) :] if data.startswith(bom) else data
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = body.count(b"\n", 0, exc.start) + 1
        sample = body[exc.start : exc.start + 4]
        raise ColorTableError(
            f"{path}:{line}: undecodable bytes (not UTF-8 text): {sample!r}"
        ) from None
    # Other control characters (besides tab, CR, LF, form feed) mean binary garbage too.
    bad = re.search(r"[\x01-\x08\x0b\x0e-\x1f\x7f]", text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise ColorTableError(
            f"{path}:{line}: undecodable bytes (control character {bad.group()!r}), "
            "not a text colour table"
        )
    return text


def _data_lines(text: str) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of every line that is not blank or a comment."""
    out = []
    # Split on LF only (CR stripped) so line numbers match what an editor shows.
    for number, raw in enumerate(text.split("\n"), start=1):
        stripped = raw.strip()
        if stripped and not stripped.startswith("#"):
            out.append((number, stripped))
    return out


def _parse_seed(p: RowParser, lines: list[tuple[int, str]]) -> None:
    for position, (number, text) in enumerate(lines):
        fields = next(csv.reader([text], skipinitialspace=True))
        if position == 0 and is_csv_header(fields):
            continue
        if len(fields) not in (5, 6):
            raise p.error(
                number,
                f"expected 5 or 6 comma-separated fields (index,name,R,G,B[,A]), "
                f"found {len(fields)}",
            )
        _add_row(p, fields, number)


def _add_row(p: RowParser, fields: list[str], number: int) -> None:
    """Add an ``index name R G B [A]`` row (0..255 channels), as the seed and Slicer write."""
    label = p.index(fields[0], number)
    name = p.name(fields[1], number)
    color = p.channels(fields[2:5], number)
    if len(fields) == 6:
        p.alphas.append((label, p.alpha(fields[5], number, 255.0)))
    p.add(label, name, color, number)


def _parse_slicer(p: RowParser, lines: list[tuple[int, str]]) -> None:
    for number, text in lines:
        fields = text.split()
        if len(fields) not in (5, 6):
            raise p.error(
                number,
                f"expected 6 whitespace-separated fields (index name R G B A), found {len(fields)}",
            )
        _add_row(p, fields, number)


def _parse_itksnap(p: RowParser, lines: list[tuple[int, str]]) -> None:
    for number, text in lines:
        quote = text.find('"')
        if quote >= 0:
            end = text.rfind('"')
            if end == quote:
                raise p.error(number, "unterminated quoted label name")
            if text[end + 1 :].strip():
                raise p.error(number, "unexpected text after the quoted label name")
            fields = text[:quote].split()
            raw_name = text[quote : end + 1]
        else:
            parts = text.split()
            fields, raw_name = parts[:7], " ".join(parts[7:])
        if len(fields) != 7 or not raw_name:
            found = len(fields) + (1 if raw_name else 0)
            raise p.error(
                number,
                f'expected 8 fields (IDX R G B A VIS MSH "LABEL"), found {found}',
            )
        label = p.index(fields[0], number)
        color = p.channels(fields[1:4], number)
        p.alphas.append((label, p.alpha(fields[4], number, 1.0)))
        for text_flag, what in ((fields[5], "visibility flag"), (fields[6], "mesh flag")):
            p.number(text_flag, number, what)
        name = p.name(raw_name, number)
        p.add(label, name, color, number)


def _detect(path: Path, text: str, lines: list[tuple[int, str]]) -> str:
    """The dialect family from the comments and the first data line."""
    head = text[:4096].lower()
    first_number, first = lines[0]
    if "itk-snap label description" in head:
        return "itksnap"
    if "\t" in first and is_bids_header(first):
        return "bids"
    fields = first.split()
    itk_like = len(fields) >= 8 or '"' in first
    if itk_like and len(fields) >= 5 and all(is_number(f) for f in fields[1:4]):
        return "itksnap"
    if len(fields) in (5, 6) and all(is_number(f) for f in fields[2:5]):
        return "slicer-or-freesurfer"
    if names_separator(lines) is not None:
        return "names"
    if "," in first:
        return "seed"
    if len(fields) >= 2 and re.fullmatch(r"[+-]?\d+", fields[0]):
        return "slicer-or-freesurfer"  # index-first line: the parser says what is wrong with it
    raise ColorTableError(
        f"{path}:{first_number}: unrecognised colour table format: expected "
        "'index,name,R,G,B' (CSV), 'index name R G B A' (Slicer/FreeSurfer) or "
        "an ITK-SNAP label description line, 'index,name' or a BIDS dseg.tsv header"
    )


def _refine_whitespace_dialect(path: Path, text: str, alphas: list[tuple[int, float]]) -> str:
    head = text[:4096]
    if re.search(r"#\s*\$Id:\s*FreeSurferColorLUT", head, re.IGNORECASE):
        return "freesurfer"
    if re.search(r"#\s*Color table file", head, re.IGNORECASE) or path.suffix.lower() == ".ctbl":
        return "slicer"
    if len(alphas) >= 2:
        if all(a == 0 for _, a in alphas):
            return "freesurfer"  # FreeSurfer's 4th channel is transparency, 0 = opaque
        if all(a == 255 for label, a in alphas if label != 0):
            return "slicer"  # Slicer's 4th channel is opacity, 255 = opaque
    return "slicer-or-freesurfer"


def read_color_table(path: str | Path) -> ColorTable:
    """Read a colour table of any supported dialect (detected from the content).

    Raises :class:`ColorTableError` naming the file and line for a missing file, an empty or
    unrecognised table, malformed lines, out-of-range colours, negative or duplicate indices
    and binary content.
    """
    path = Path(path)
    if not path.exists():
        raise ColorTableError(f"colour table not found: {path}")
    if not path.is_file():
        raise ColorTableError(f"{path}: colour table is not a file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ColorTableError(f"{path}: cannot read colour table: {exc.strerror or exc}") from None
    text = _decode(path, data)
    lines = _data_lines(text)
    if not lines:
        raise ColorTableError(f"{path}:1: colour table is empty (no entries)")
    dialect = _detect(path, text, lines)
    parser = RowParser(path)
    if dialect == "seed":
        _parse_seed(parser, lines)
    elif dialect == "names":
        parse_names(parser, lines, names_separator(lines) or ",")
    elif dialect == "bids":
        parse_bids(parser, lines)
    elif dialect == "itksnap":
        _parse_itksnap(parser, lines)
    else:
        _parse_slicer(parser, lines)
        dialect = _refine_whitespace_dialect(path, text, parser.alphas)
    if not parser.entries:
        raise ColorTableError(f"{path}:{lines[-1][0]}: colour table has a header but no entries")
    return ColorTable(path=path, dialect=dialect, entries=parser.entries)


# --------------------------------------------------------------------------------------------
# Resolving the structures of a volume

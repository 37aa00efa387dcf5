"""The structures of a label field: a name and an sRGB colour for every label in the volume.

Names and colours come from the colour table (:mod:`.read`), else from the segment names
and colours a file records (3D Slicer's ``.seg.nrrd``), else ``label_<n>`` with a generated
colour distinct from every other; one warning line for each kind of mismatch.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Iterable

from ..colors import distinct_colors
from ..errors import InputError
from .read import ColorTable

__all__ = ["SeriesNames", "resolve_structures", "safe_name"]

# How many labels a warning lists before it summarises the rest.
_MAX_LISTED = 10


def _list_labels(labels: list[int]) -> str:
    shown = ", ".join(str(v) for v in labels[:_MAX_LISTED])
    if len(labels) > _MAX_LISTED:
        shown += f", … ({len(labels) - _MAX_LISTED} more)"
    return shown


def _segment_parts(value) -> tuple[str | None, tuple[float, float, float] | None]:
    """(name, colour) from a ``(name, colour|None)`` tuple or an object with name/color."""
    if value is None:
        return None, None
    if hasattr(value, "name"):
        name, color = value.name, getattr(value, "color", None)
    else:
        name, color = (*tuple(value), None, None)[:2]
    name = str(name).strip() if name is not None and str(name).strip() else None
    if color is not None:
        color = tuple(float(c) for c in tuple(color)[:3])
        if len(color) != 3:
            color = None
    return name, color


#: A structure's name and sRGB colour in 0..1.
Named = tuple[str, tuple[float, float, float]]


def resolve_structures(
    present: Iterable[int],
    table: ColorTable | None,
    segments: dict[int, tuple[str, tuple | None]] | None = None,
) -> tuple[dict[int, Named], list[str]]:
    """Name and colour every label present in the volume: ``({label: (name, srgb)}, warnings)``.

    * Label 0 (background) is never included.
    * With a ``table``, its name and colour are used. A present label missing from the table is
      named from ``segments`` if that has it, else ``label_<n>``, and gets a generated colour
      distinct from the table's colours (unless ``segments`` gives one); each is warned about.
      Table rows absent from the volume are reported in one warning and not returned.
    * Without a table, names and colours come from ``segments`` (what the image file embeds,
      e.g. a Slicer ``.seg.nrrd``) where given, else ``label_<n>`` and generated colours.

    ``segments`` values may be ``(name, colour | None)`` tuples or objects with ``name`` and
    ``color`` attributes (``labelfield.Segment``). Colours are sRGB in 0..1.
    """
    labels = sorted({int(v) for v in present} - {0})
    segments = segments or {}
    result, generated = _name_labels(labels, table, segments)
    warnings: list[str] = []
    if table is not None:
        warnings += _not_in_table_warnings(labels, table, result, generated)
        warnings += _unused_entries_warnings(labels, table)
    elif segments:
        warnings += _unnamed_segments_warnings(labels, segments)
    return result, warnings


def _name_labels(
    labels: list[int], table: ColorTable | None, segments: dict, generated_before: int = 0
) -> tuple[dict[int, Named], list[int]]:
    """Each label's name and colour: the table's entry, else the segment's name and colour,
    else ``label_<n>``; a label left without a colour (a name-only table's too) gets a
    generated one, distinct from the table's and the segments' colours (and from the first
    ``generated_before`` generated ones, given to labels named before). Returns
    ``({label: (name, srgb)}, the labels whose colour was generated)``, the result in label
    order."""
    result: dict[int, Named] = {}
    needs_color: list[int] = []
    for label in labels:
        entry = table.entries.get(label) if table is not None else None
        if entry is not None and entry.color is not None:
            result[label] = (entry.name, tuple(entry.color))
            continue
        seg_name, seg_color = _segment_parts(segments.get(label))
        name = entry.name if entry is not None else seg_name or f"label_{label}"
        if seg_color is not None:
            result[label] = (name, seg_color)
        else:
            needs_color.append(label)
            result[label] = (name, (0.0, 0.0, 0.0))  # placeholder keeps label order
    colors = distinct_colors(generated_before + len(needs_color), _colors_in_use(table, segments))
    for label, color in zip(needs_color, colors[generated_before:], strict=True):
        result[label] = (result[label][0], color)
    return result, needs_color


def _colors_in_use(table: ColorTable | None, segments: dict) -> list[tuple[float, float, float]]:
    """The colours a generated colour must stay distinct from: the table's, then the
    segments'."""
    avoid: list[tuple[float, float, float]] = []
    if table is not None:
        avoid.extend(e.color for e in table.entries.values() if e.color is not None)
    for _, color in (_segment_parts(v) for v in segments.values()):
        if color is not None:
            avoid.append(color)
    return avoid


def _not_in_table_warnings(
    labels: list[int], table: ColorTable, result: dict[int, Named], generated: list[int]
) -> list[str]:
    """One warning for each of the first present labels missing from the table (saying where
    its colour came from), one summing up the rest."""
    table_name = table.path.name
    not_in_table = [label for label in labels if table.entries.get(label) is None]
    warnings = []
    for label in not_in_table[:_MAX_LISTED]:
        how = "a generated colour" if label in generated else "the colour the image gives it"
        warnings.append(
            f"label {label} is in the volume but not in colour table {table_name}; "
            f"named {result[label][0]!r} with {how}"
        )
    if len(not_in_table) > _MAX_LISTED:
        rest = not_in_table[_MAX_LISTED:]
        warnings.append(
            f"{len(rest)} more labels are in the volume but not in colour table "
            f"{table_name} ({_list_labels(rest)}); named label_<n> with generated colours"
        )
    return warnings


def _unused_entries_warnings(labels: list[int], table: ColorTable) -> list[str]:
    """The one warning about the table's entries (but 0) absent from the volume, if any."""
    present_set = set(labels)
    unused = sorted(lab for lab in table.entries if lab != 0 and lab not in present_set)
    if not unused:
        return []
    return [
        f"{len(unused)} colour table entr{'y is' if len(unused) == 1 else 'ies are'} "
        f"not in the volume (labels {_list_labels(unused)}); skipped"
    ]


def _unnamed_segments_warnings(labels: list[int], segments: dict) -> list[str]:
    """The one warning about the labels the image's segments give no name, if any."""
    unnamed = [label for label in labels if _segment_parts(segments.get(label))[0] is None]
    if not unnamed:
        return []
    return [
        f"{len(unnamed)} label{'s' if len(unnamed) != 1 else ''} in the volume "
        f"{'have' if len(unnamed) != 1 else 'has'} no name in the image "
        f"({_list_labels(unnamed)}); named label_<n>"
    ]


class SeriesNames:
    """Names and colours of the labels of a label field over time, met a time point at a time:
    each label is named when it first occurs, as :func:`resolve_structures` names it, and
    keeps its name and colour at every later time point; generated colours continue one
    sequence (:func:`.colors.distinct_colors` is prefix-stable), so they stay distinct from
    every earlier one. The labels of the first time point get the colours a conversion of it
    alone gives them."""

    def __init__(self, table: ColorTable | None) -> None:
        self.table = table
        self.named: dict[int, Named] = {}
        self._generated = 0

    def name(self, present: Iterable[int], segments: dict | None = None) -> dict[int, Named]:
        """The name and colour of each present label (those new here are named now)."""
        labels = sorted({int(v) for v in present} - {0})
        new = [label for label in labels if label not in self.named]
        if new:
            result, generated = _name_labels(new, self.table, segments or {}, self._generated)
            self.named.update(result)
            self._generated += len(generated)
        return {label: self.named[label] for label in labels}


# --------------------------------------------------------------------------------------------
# File names


def safe_name(name: str) -> str:
    """A file-name-safe form of a structure name: lowercase ASCII ``[a-z0-9_-]``, ≤ 60 chars.

    Accents are dropped (``é`` → ``e``), every run of other characters becomes one ``_``,
    leading/trailing ``_``/``-`` are removed; never empty (``"unnamed"``).
    """
    ascii_name = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode()
    cleaned = re.sub(r"[^a-z0-9_-]+", "_", ascii_name.lower())
    cleaned = re.sub(r"_+", "_", cleaned).strip("_-")
    cleaned = cleaned[:60].rstrip("_-")
    return cleaned or "unnamed"


def select_labels(
    present: list[int],
    wanted: set[int] | None,
    warn: Callable[[str], None],
    *,
    filtered: bool = False,
) -> list[int]:
    """The labels to convert: those present, or those of ``--labels`` present (warning about
    the rest). ``filtered``: ``present`` holds only labels of ``wanted`` already (as
    ``group_voxels(wanted=...)`` finds them), so none present means none of those asked for,
    not a field of background only."""
    if not present and not (filtered and wanted):
        raise InputError("the label field holds only background (every voxel is 0)")
    if wanted is None:
        return present
    chosen = [label for label in present if label in wanted]
    missing = sorted(wanted - set(chosen))
    if not chosen:
        raise InputError("none of the labels asked for with --labels occur in the volume")
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        warn(f"{len(missing)} labels asked for do not occur in the volume: {shown}")
    return chosen

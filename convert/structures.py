"""The structures of a label field: a name and an sRGB colour for every label in the volume.

Names and colours come from the colour table (:mod:`.colortables`), else from the segment names
and colours a file records (3D Slicer's ``.seg.nrrd``), else ``label_<n>`` with a generated
colour distinct from every other; one warning line for each kind of mismatch.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Iterable

from .colors import distinct_colors
from .colortables import ColorTable
from .errors import InputError

__all__ = ["resolve_structures", "safe_name"]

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


def resolve_structures(
    present: Iterable[int],
    table: ColorTable | None,
    segments: dict[int, tuple[str, tuple | None]] | None = None,
) -> tuple[dict[int, tuple[str, tuple[float, float, float]]], list[str]]:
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
    warnings: list[str] = []
    result: dict[int, tuple[str, tuple[float, float, float]]] = {}
    needs_color: list[int] = []
    names: dict[int, str] = {}
    avoid: list[tuple[float, float, float]] = []

    if table is not None:
        avoid.extend(e.color for e in table.entries.values())
    for _, color in (_segment_parts(v) for v in segments.values()):
        if color is not None:
            avoid.append(color)

    not_in_table: list[int] = []
    for label in labels:
        entry = table.entries.get(label) if table is not None else None
        if entry is not None:
            result[label] = (entry.name, tuple(entry.color))
            continue
        seg_name, seg_color = _segment_parts(segments.get(label))
        names[label] = seg_name or f"label_{label}"
        if table is not None:
            not_in_table.append(label)
        if seg_color is not None:
            result[label] = (names[label], seg_color)
        else:
            needs_color.append(label)
            result[label] = (names[label], (0.0, 0.0, 0.0))  # placeholder keeps label order

    for label, color in zip(needs_color, distinct_colors(len(needs_color), avoid), strict=True):
        result[label] = (names[label], color)

    if table is not None:
        table_name = table.path.name
        for label in not_in_table[:_MAX_LISTED]:
            warnings.append(
                f"label {label} is in the volume but not in colour table {table_name}; "
                f"named {names[label]!r} with a generated colour"
                if label in needs_color
                else f"label {label} is in the volume but not in colour table {table_name}; "
                f"named {names[label]!r} with the colour the image gives it"
            )
        if len(not_in_table) > _MAX_LISTED:
            rest = not_in_table[_MAX_LISTED:]
            warnings.append(
                f"{len(rest)} more labels are in the volume but not in colour table "
                f"{table_name} ({_list_labels(rest)}); named label_<n> with generated colours"
            )
        present_set = set(labels)
        unused = sorted(lab for lab in table.entries if lab != 0 and lab not in present_set)
        if unused:
            warnings.append(
                f"{len(unused)} colour table entr{'y is' if len(unused) == 1 else 'ies are'} "
                f"not in the volume (labels {_list_labels(unused)}); skipped"
            )
    elif segments:
        unnamed = [label for label in labels if _segment_parts(segments.get(label))[0] is None]
        if unnamed:
            warnings.append(
                f"{len(unnamed)} label{'s' if len(unnamed) != 1 else ''} in the volume "
                f"{'have' if len(unnamed) != 1 else 'has'} no name in the image "
                f"({_list_labels(unnamed)}); named label_<n>"
            )
    return result, warnings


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
    present: list[int], wanted: set[int] | None, warn: Callable[[str], None]
) -> list[int]:
    """The labels to convert: those present, or those of ``--labels`` present (warning about
    the rest)."""
    if not present:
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

"""What an atlas holds, without converting it: ``label-volumes info``.

For a converted folder the facts come from its ``atlas.json``; for any input ``convert`` reads
(a label field file, a BrainGlobe atlas, an OME-Zarr label image) the field is read and every
label's voxels are counted here, block by block (:func:`census`: slabs of at most
:data:`SLAB_VOXELS` voxels of an array in memory, one chunk at a time of a chunked one, so
memory stays bounded), with the names, acronyms and hierarchy ``convert`` would record. Both
give the same :class:`AtlasInfo`: labels, names, acronyms, parents (the tree), voxel counts,
world bounds in mm (the boxes around the voxel centres, as atlas.json's ``bbox_world``),
units and space, as text lines (:meth:`AtlasInfo.lines`) or one JSON document
(:meth:`AtlasInfo.to_json`). No bpy, no OpenVDB.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import ArgumentError
from .grids.chunked import ChunkedLabels
from .labelcheck import check_label_field
from .labelfield import LabelField
from .manifest import Group, Manifest, Structure, is_atlas_folder, read_manifest
from .pipeline import hierarchy_groups
from .readers import format_of, read_label_field
from .series import Source, TimeSeries, one_path, open_series
from .tables.hierarchy import tree_rows
from .tables.read import ColorTable, read_color_table
from .tables.structures import resolve_structures, select_labels

__all__ = ["SLAB_VOXELS", "AtlasInfo", "Census", "atlas_info", "census"]

#: An array in memory is counted in slabs along k of at most this many voxels.
SLAB_VOXELS = 1 << 21
#: What a converted folder is called where a label field's format is named.
CONVERTED = "converted atlas"
#: The facts given of each group, and of each structure (atlas.json's names for them).
GROUP_KEYS = ("label", "name", "acronym", "parent", "id_path")
STRUCTURE_KEYS = (*GROUP_KEYS, "voxel_count", "bbox_world")


def _pick(item: Structure | Group, keys: tuple[str, ...]) -> dict[str, Any]:
    return {key: getattr(item, key) for key in keys}


@dataclass
class AtlasInfo:
    """The facts ``info`` gives: ``manifest`` is the folder's atlas.json, or for a label field
    what ``convert`` would record (its structures without grid files)."""

    source: Path
    #: The input's format name (``MetaImage``, ``BrainGlobe atlas``), or :data:`CONVERTED`.
    format: str
    manifest: Manifest
    #: What the reader chose (an OME-Zarr pyramid level), one line each.
    notes: list[str] = field(default_factory=list)

    @property
    def converted(self) -> bool:
        """Whether the source is a converted folder."""
        return self.format == CONVERTED

    def bounds_world(self) -> list[list[float]]:
        """[[xmin, ymin, zmin], [xmax, ymax, zmax]] around every structure's voxel centres."""
        boxes = np.array([s.bbox_world for s in self.manifest.structures], dtype=float)
        return [boxes[:, 0].min(0).tolist(), boxes[:, 1].max(0).tolist()]

    def to_json(self) -> dict[str, Any]:
        """The facts as one JSON object (the same as :meth:`lines` shows); of a series also
        its ``time_points`` and ``time_unit``, and each structure's ``time_points``."""
        m = self.manifest
        series = ("time_points",) if m.time_points is not None else ()
        return {
            "source": str(self.source),
            "format": self.format,
            "converted": self.converted,
            "converted_from": m.source_path if self.converted else None,
            "dims": list(m.dims),
            "spacing": list(m.spacing),
            "space": m.space,
            "units": m.units,
            "index_to_world": m.file_index_to_world or m.index_to_world,
            "bounds_world": self.bounds_world(),
            "voxel_count": sum(s.voxel_count for s in m.structures),
            "notes": list(self.notes),
            "structures": [_pick(s, STRUCTURE_KEYS + series) for s in m.structures],
            "groups": [_pick(g, GROUP_KEYS) for g in m.groups],
        } | ({"time_points": m.time_points, "time_unit": m.time_unit} if series else {})

    def lines(self) -> list[str]:
        """The facts as text: the atlas first, then a table of its structures (a hierarchy as
        an indented tree, its groups with ``-`` for voxels and bounds)."""
        m = self.manifest
        if self.converted:
            what = f"{CONVERTED} (from {m.source_path})"
        else:
            what = f"{self.format} label field, not converted"
        lo, hi = self.bounds_world()
        total = sum(s.voxel_count for s in m.structures)
        count = f"{len(m.structures)} structures, {total} voxels"
        head = [
            f"{self.source}: {what}",
            *self.notes,
            f"{' x '.join(map(str, m.dims))} voxels of {' x '.join(_num(s) for s in m.spacing)} "
            f"mm, space {m.space}, units {m.units}",
            "world bounds (mm): "
            + ", ".join(f"{a} {_num(lo[n])} .. {_num(hi[n])}" for n, a in enumerate("xyz")),
            count + (f", {len(m.groups)} groups" if m.groups else ""),
            *([time_line(m.time_points, m.time_unit)] if m.time_points is not None else []),
            "",
        ]
        return head + _table(m)


def _num(value: float) -> str:
    return f"{value:.6g}"


#: The times a series' line shows before it elides the middle ones.
TIMES_SHOWN = 8


def time_line(times: list[float], unit: str | None) -> str:
    """A series' line: how many time points and their times (``5 time points (s): 0, 0.5,
    1, 1.5, 2``), the middle ones elided past :data:`TIMES_SHOWN`."""
    shown = [_num(t) for t in times]
    if len(shown) > TIMES_SHOWN:
        shown = [*shown[: TIMES_SHOWN // 2], "...", *shown[-TIMES_SHOWN // 2 :]]
    return f"{len(times)} time points ({unit or 's'}): {', '.join(shown)}"


def _table(m: Manifest) -> list[str]:
    """The structure table's lines: label, voxels, x, y and z ranges (mm), the name."""
    by_label = {s.label: s for s in m.structures}
    if m.groups or any(s.id_path for s in m.structures):
        order = [(r.label, r.depth) for r in tree_rows(m)]
    else:
        order = [(s.label, 0) for s in m.structures]
    named = {g.label: g for g in m.groups} | by_label
    rows = [["LABEL", "VOXELS", "X (MM)", "Y (MM)", "Z (MM)", "NAME"]]
    for label, depth in order:
        node = named[label]
        s = by_label.get(label)
        if s is None:
            counts = ["-"] * 4
        else:
            box = s.bbox_world
            counts = [str(s.voxel_count)] + [
                f"{_num(box[0][n])}..{_num(box[1][n])}" for n in range(3)
            ]
        acronym = f" [{node.acronym}]" if node.acronym else ""
        rows.append([str(label), *counts, "  " * depth + node.name + acronym])
    widths = [max(len(r[n]) for r in rows) for n in range(5)]
    lines = []
    for r in rows:
        cells = [r[0].rjust(widths[0]), r[1].rjust(widths[1])]
        lines.append("  ".join(cells + [r[n].ljust(widths[n]) for n in (2, 3, 4)] + [r[5]]))
    return lines


def atlas_info(
    source: Source,
    *,
    colors: str | Path | None = None,
    level: int | None = None,
    voxel_size: float | None = None,
    warn: Callable[[str], None] = lambda message: None,
) -> AtlasInfo:
    """The facts of a converted folder, or of a label field (read and counted, not converted).

    ``colors`` names a label field's structures as ``convert --colors`` would; ``level`` and
    ``voxel_size`` choose an OME-Zarr pyramid level; ``warn`` hears the naming warnings.

    Raises:
        InputError: one line, where the source cannot be read or is not a label field (an
            intensity image, only background, an OME-Zarr image rather than its labels).
        ArgumentError: for ``colors``, ``level`` or ``voxel_size`` with a converted folder.
    """
    if isinstance(source, str | os.PathLike) and is_atlas_folder(Path(source)):
        source = Path(source)
        if colors is not None or level is not None or voxel_size is not None:
            raise ArgumentError(
                f"--colors, --level and --voxel-size are for label fields: {source} is a "
                "converted folder (its names and level were chosen when it was converted)"
            )
        return AtlasInfo(source, CONVERTED, read_manifest(source))
    table = read_color_table(colors) if colors is not None else None
    series = open_series(source, level=level, voxel_size=voxel_size)
    if series is not None:
        return _series_info(series, table, warn)
    source = one_path(source)
    field_ = read_label_field(source, level=level, voxel_size=voxel_size)
    hierarchical = any(s.id_path for s in field_.segments.values())
    if not (hierarchical or isinstance(field_.labels, ChunkedLabels)):
        check_label_field(field_.labels, source)  # as convert does: an MRI is no atlas
    m = field_.index_to_world()
    found = census(field_.labels, m)
    select_labels(found.labels.tolist(), None, warn)  # refuses a field of background only
    named, warnings = resolve_structures(found.labels.tolist(), table, field_.segments or None)
    for message in warnings:
        warn(message)
    structures = []
    for n, label in enumerate(found.labels.tolist()):
        name, color = named[label]
        box = [found.lo[n].tolist(), found.hi[n].tolist()]
        structures.append(Structure(label, name, list(color), "", int(found.counts[n]), box))
    manifest = _manifest(field_, m, structures)
    fmt = format_of(source)
    return AtlasInfo(source, fmt.name if fmt else "label field", manifest, list(field_.notes))


def _series_info(
    series: TimeSeries, table: ColorTable | None, warn: Callable[[str], None]
) -> AtlasInfo:
    """The facts of a label field over time, read a time point at a time: each label's largest
    count, the box around all its boxes and the time points where it has voxels."""
    frames, parts, manifest, notes = series.frames(), [], None, list(series.notes)
    segments: dict = {}
    for t in range(series.count):
        field_ = next(frames)
        if manifest is None:
            if not isinstance(field_.labels, ChunkedLabels):
                check_label_field(field_.labels, field_.source or series.source)
            manifest, notes = _manifest(field_, field_.index_to_world(), []), notes + field_.notes
            segments = field_.segments
        parts.append((t, census(field_.labels, field_.index_to_world())))
        del field_  # one time point at a time
    found = _merge([part for _, part in parts], largest=True)
    select_labels(found.labels.tolist(), None, warn)  # refuses a series of background only
    named, warnings = resolve_structures(found.labels.tolist(), table, segments or None)
    for message in warnings:
        warn(message)
    assert manifest is not None
    present = [(t, set(part.labels.tolist())) for t, part in parts]
    for n, label in enumerate(found.labels.tolist()):
        name, color = named[label]
        box = [found.lo[n].tolist(), found.hi[n].tolist()]
        s = Structure(label, name, list(color), "", int(found.counts[n]), box)
        s.time_points = [t for t, labels in present if label in labels]
        manifest.structures.append(s)
    manifest.source_path = str(series.source)
    manifest.time_points, manifest.time_unit = series.times, "s"
    return AtlasInfo(series.source, series.kind, manifest, notes)


def _manifest(field_: LabelField, m: np.ndarray, structures: list[Structure]) -> Manifest:
    """What convert would record of the field, without grids (no files, no smoothing)."""
    rows = [[float(v) for v in row] for row in m]
    groups: list[Group] = hierarchy_groups(structures, field_)
    return Manifest(
        source_path=str(field_.source),
        source_sha256="",
        dims=list(field_.dims),
        spacing=[float(s) for s in field_.spacing],
        origin=[float(o) for o in field_.origin],
        direction=[[float(v) for v in row] for row in field_.direction],
        space=field_.space,
        index_to_world=rows,
        smooth_sigma_voxels=0.0,
        half_float=False,
        converter_version=__version__,
        structures=structures,
        groups=groups,
        file_index_to_world=rows,
    )


# --------------------------------------------------------------------------------------------
# Counting a label field


@dataclass
class Census:
    """Every non-zero label of a field (increasing), its voxel count and the world box of its
    voxel centres (``lo``, ``hi``: one row of x, y, z per label)."""

    labels: np.ndarray
    counts: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def census(labels: np.ndarray | ChunkedLabels, index_to_world: np.ndarray) -> Census:
    """Count every label's voxels and find its world box, one block at a time (empty where
    every voxel is background)."""
    m = np.asarray(index_to_world, dtype=float)
    total = Census(*_empty())
    for origin, block in _blocks(labels):
        part = _block_census(block, origin, m)
        if part is not None:
            total = _merge([total, part])
    return total


def _empty() -> tuple[np.ndarray, ...]:
    return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))


def _blocks(labels: np.ndarray | ChunkedLabels) -> Iterator[tuple[tuple[int, int, int], Any]]:
    """(origin ijk, block [i, j, k]): the chunks of a chunked field, slabs along k of one in
    memory."""
    if isinstance(labels, ChunkedLabels):
        for slab in labels.slabs():
            yield from slab
        return
    ni, nj, nk = labels.shape
    step = max(1, SLAB_VOXELS // max(1, ni * nj))
    for k0 in range(0, nk, step):
        yield (0, 0, k0), labels[:, :, k0 : k0 + step]


def _block_census(block: np.ndarray, origin: tuple[int, int, int], m: np.ndarray) -> Census | None:
    """One block's labels, counts and world boxes (the formulas of ``density.world_bounds``)."""
    mask = block != 0
    if not mask.any():
        return None
    values = block[mask]  # in the order np.nonzero gives the indices
    ijk = [c + o for c, o in zip(np.nonzero(mask), origin, strict=True)]
    order = np.argsort(values, kind="stable")
    values = values[order]
    starts = np.flatnonzero(np.concatenate(([True], values[1:] != values[:-1])))
    counts = np.diff(np.concatenate((starts, [values.size])))
    lo, hi = np.empty((starts.size, 3)), np.empty((starts.size, 3))
    for axis, row in enumerate(m[:3]):
        used = [a for a in range(3) if row[a]]
        if len(used) <= 1:  # axis-aligned: the extreme indices suffice
            a = used[0] if used else 0
            c = ijk[a][order]
            ends = np.stack([np.minimum.reduceat(c, starts), np.maximum.reduceat(c, starts)])
            ends = ends.astype(float) * row[a] + row[3]
        else:
            w = (row[3] + sum(row[a] * ijk[a].astype(np.float64) for a in used))[order]
            ends = np.stack([np.minimum.reduceat(w, starts), np.maximum.reduceat(w, starts)])
        lo[:, axis], hi[:, axis] = ends.min(0), ends.max(0)
    return Census(values[starts].astype(np.int64), counts.astype(np.int64), lo, hi)


def _merge(parts: list[Census], largest: bool = False) -> Census:
    """Parts of a field as one census: counts added (the largest kept, of time points),
    boxes joined, label by label."""
    labels = np.concatenate([p.labels for p in parts])
    order = np.argsort(labels, kind="stable")
    labels = labels[order]
    if not labels.size:
        return Census(*_empty())
    starts = np.flatnonzero(np.concatenate(([True], labels[1:] != labels[:-1])))
    counts = (np.maximum if largest else np.add).reduceat(
        np.concatenate([p.counts for p in parts])[order], starts
    )
    lo = np.minimum.reduceat(np.concatenate([p.lo for p in parts])[order], starts)
    hi = np.maximum.reduceat(np.concatenate([p.hi for p in parts])[order], starts)
    return Census(labels[starts], counts, lo, hi)

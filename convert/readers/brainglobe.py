"""BrainGlobe atlas folders (brainglobe-atlasapi's layouts), classic and version 3.

Classic (``~/.brainglobe/allen_mouse_25um_v1.2/``): ``metadata.json`` (``resolution`` in um per
array axis, ``orientation`` such as ``asr``, ``shape``), ``structures.json`` (``id``,
``acronym``, ``name``, ``rgb_triplet``, ``structure_id_path``) and ``annotation.tiff`` (uint32
ids, array axes in the orientation's order).

Version 3 (``<root>/atlases/<name>_<res>um/<version>/manifest.json``): the manifest's
``resolution``, ``orientation``, ``terminology`` and ``annotation_set`` (their ``location`` is
relative to ``<root>``); names, acronyms, colours and the tree in
``<terminology>/terminology.csv`` (``identifier``, ``parent_identifier``, ``annotation_value``,
``name``, ``abbreviation``, ``color_hex_triplet``, ``root_identifier_path``) and the ids in the
OME-Zarr ``<annotation_set>/annotations_compressed.ome.zarr``, whose axes carry anatomical
orientations; the pyramid level whose voxels are the manifest's resolution is read.

World axes, both layouts: x to the right, y anterior, z superior (RAS), in mm; the atlas's
left-posterior-inferior corner voxel is at (0, 0, 0). An orientation letter names the side an
array axis starts at (``asr``: axis 0 runs from anterior to posterior, 1 from superior to
inferior, 2 from right to left).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..colors import rgb255_to_unit
from ..errors import InputError
from ..grids.hemispheres import BRAINGLOBE_MAP, SYMMETRIC, said_symmetric
from ..labelfield import Segment
from ._common import READING, Peak, Raw, check_fits_memory, reading_bytes
from .omezarr import read_omezarr

CLASSIC_FILES = ("metadata.json", "structures.json", "annotation.tiff")
V3_MANIFEST = "manifest.json"
V3_ANNOTATION = "annotations_compressed.ome.zarr"
V3_TERMINOLOGY = "terminology.csv"

#: Orientation letter (the side an array axis starts at) -> world RAS direction of the axis.
LETTERS = {
    "a": (0, -1, 0), "p": (0, 1, 0), "s": (0, 0, -1),
    "i": (0, 0, 1), "r": (-1, 0, 0), "l": (1, 0, 0),
}  # fmt: skip


def is_brainglobe(path: Path) -> bool:
    """Whether ``path`` is a BrainGlobe atlas folder of either layout."""
    return path.is_dir() and (_is_classic(path) or _v3_manifest(path) is not None)


def _is_classic(path: Path) -> bool:
    return all((path / name).is_file() for name in CLASSIC_FILES)


def _v3_manifest(path: Path) -> Path | None:
    """The version 3 manifest of ``path`` (the version folder, or its atlas folder: the
    newest version), or None."""
    candidates = [path / V3_MANIFEST, *sorted(path.glob(f"*/{V3_MANIFEST}"), reverse=True)]
    for manifest in candidates:
        if manifest.is_file():
            try:
                data = json.loads(manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and "annotation_set" in data:
                return manifest
    return None


def read_brainglobe(path: Path, *, peak: Peak = READING, **_: Any) -> Raw:
    """Read a BrainGlobe atlas folder: its annotation, names, colours and hierarchy (the
    classic annotation.tiff, read whole, once its header shows that the run ``peak``
    describes fits in memory; version 3's OME-Zarr as :func:`.omezarr.read_omezarr` does)."""
    if _is_classic(path):
        return _read_classic(path, peak)
    manifest = _v3_manifest(path)
    if manifest is None:
        raise InputError(f"{path}: not a BrainGlobe atlas folder")
    return _read_v3(manifest, peak)


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None


def _read_classic(path: Path, peak: Peak) -> Raw:
    meta = _json(path / "metadata.json")
    try:
        import tifffile
    except ImportError:
        raise InputError(
            f"{path}: reading a BrainGlobe annotation.tiff needs the 'tifffile' package: "
            "pip install tifffile"
        ) from None
    try:
        quiet = logging.getLogger("tifffile")  # it logs each damaged tag it skips
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            with tifffile.TiffFile(path / "annotation.tiff") as tif:
                series = tif.series[0]  # what imread reads: the header says its size
                dtype = np.dtype(series.dtype)
                voxels = math.prod(int(n) for n in series.shape)
                check_fits_memory(
                    path / "annotation.tiff", voxels, dtype, peak, reading=reading_bytes(dtype)
                )
                data = tif.asarray()
        finally:
            quiet.setLevel(level)
    except InputError:
        raise
    except Exception as exc:  # tifffile raises many kinds for a damaged file
        raise InputError(f"{path / 'annotation.tiff'}: cannot read ({exc})") from None
    if data.ndim != 3:
        raise InputError(f"{path / 'annotation.tiff'}: not a 3D stack (shape {data.shape})")
    shape = meta.get("shape")
    if shape is not None and list(shape) != list(data.shape):
        raise InputError(
            f"{path}: annotation.tiff holds {list(data.shape)} voxels, metadata.json says "
            f"{list(shape)}"
        )
    res_um, orientation = _resolution_orientation(meta, path / "metadata.json")
    direction = _letters_direction(orientation, path)
    spacing = np.asarray(res_um[::-1], dtype=float) / 1000.0
    labels = data.transpose(2, 1, 0)  # i = the last (fastest) array axis
    origin = _corner_origin(direction, spacing, labels.shape)
    structures = _json(path / "structures.json")
    segments = _segments_from_json(structures, path / "structures.json")
    note = _note(meta.get("name", path.name), "classic", res_um, orientation)
    raw = Raw(labels, spacing, origin, direction, "RAS", segments, [note])
    raw.hemispheres = _hemispheres(path, meta, data.shape, tifffile)
    return raw


def _hemispheres(path: Path, meta: dict, shape: tuple, tifffile: Any) -> Any:
    """The atlas's hemisphere map (``hemispheres.tiff``, indexed [i, j, k] as the labels),
    "symmetric" where metadata.json says so and there is no map, or None."""
    file = path / BRAINGLOBE_MAP
    if not file.is_file():
        return SYMMETRIC if said_symmetric(meta) else None
    try:
        data = tifffile.imread(file)
    except Exception as exc:  # tifffile raises many kinds for a damaged file
        raise InputError(f"{file}: cannot read ({exc})") from None
    if data.shape != tuple(shape):
        raise InputError(f"{file}: holds {list(data.shape)} voxels, annotation.tiff "
                         f"{list(shape)}")  # fmt: skip
    return data.transpose(2, 1, 0).astype(np.uint8, copy=False)  # a view where uint8


def _read_v3(manifest: Path, peak: Peak) -> Raw:
    meta = _json(manifest)
    root = manifest.parents[3] if len(manifest.parents) > 3 else manifest.parent
    try:
        terminology = root / meta["terminology"]["location"].lstrip("/") / V3_TERMINOLOGY
        annotation = root / meta["annotation_set"]["location"].lstrip("/") / V3_ANNOTATION
    except (KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"{manifest}: no terminology or annotation_set location ({exc})") from None
    for needed in (terminology, annotation):
        if not needed.exists():
            raise InputError(f"{manifest}: the atlas's {needed.name} is missing ({needed})")
    res_um, orientation = _resolution_orientation(meta, manifest)
    level = _level_of_resolution(annotation, res_um)
    raw = read_omezarr(annotation, level=level, peak=peak, level_option=False)
    raw.origin = _corner_origin(np.asarray(raw.direction), np.asarray(raw.spacing),
                                raw.data.shape)  # fmt: skip
    raw.space = "RAS"
    raw.segments = _segments_from_csv(terminology)
    raw.hemispheres = SYMMETRIC if said_symmetric(meta) else None
    raw.notes = [_note(meta.get("name", manifest.parent.parent.name), "version 3", res_um,
                       orientation)]  # fmt: skip
    return raw


def _resolution_orientation(meta: dict, where: Path) -> tuple[list[float], str]:
    try:
        res = [float(v) for v in meta["resolution"]]
        orientation = str(meta.get("orientation", "asr")).lower()
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: no usable resolution ({exc})") from None
    if len(res) != 3 or not all(v > 0 for v in res):
        raise InputError(f"{where}: resolution must be three positive numbers (um), got {res}")
    return res, orientation


def _letters_direction(orientation: str, where: Path) -> np.ndarray:
    """Columns: world directions of index axes i, j, k (array axes 2, 1, 0)."""
    axes = {frozenset("ap"), frozenset("si"), frozenset("rl")}
    if (
        len(orientation) != 3
        or any(c not in LETTERS for c in orientation)
        or {next(a for a in axes if c in a) for c in orientation} != axes
    ):
        raise InputError(f"{where}: orientation {orientation!r} is not like 'asr'")
    return np.array([LETTERS[c] for c in reversed(orientation)], dtype=float).T


def _corner_origin(direction: np.ndarray, spacing: np.ndarray, dims: tuple) -> np.ndarray:
    """The origin that puts the lowest corner voxel (every world axis) at 0."""
    extent = direction @ (np.asarray(spacing, float) * (np.asarray(dims, float) - 1))
    return -np.minimum(extent, 0.0)


def _level_of_resolution(annotation: Path, res_um: list[float]) -> int | None:
    """The pyramid level whose scale (mm, array axes) is the atlas's resolution."""
    from .zarrio import group_attributes

    ms = (group_attributes(annotation).get("multiscales") or [{}])[0]
    for n, d in enumerate(ms.get("datasets") or []):
        for t in d.get("coordinateTransformations") or []:
            if t.get("type") == "scale" and np.allclose(
                np.asarray(t["scale"][-3:], float), np.asarray(res_um) / 1000.0
            ):
                return n
    return None


def _note(name: str, layout: str, res_um: list[float], orientation: str) -> str:
    res = "x".join(f"{v:g}" for v in res_um)
    return (
        f"BrainGlobe atlas {name} ({layout} layout, {res} um, orientation {orientation}): "
        "world x right, y anterior, z superior, in mm"
    )


def _segment(value: int, name: str, acronym: str, rgb: Any, id_path: list[int]) -> Segment:
    color = rgb255_to_unit(*(float(c) for c in list(rgb)[:3])) if rgb is not None else None
    path = tuple(int(v) for v in id_path) or (value,)
    parent = path[-2] if len(path) > 1 else None
    return Segment(str(name), color, str(acronym), parent, path)


def _segments_from_json(structures: Any, where: Path) -> dict[int, Segment]:
    if not isinstance(structures, list):
        raise InputError(f"{where}: not a list of structures")
    out: dict[int, Segment] = {}
    try:
        for s in structures:
            value = int(s["id"])
            id_path = s.get("structure_id_path") or [value]
            acronym = s.get("acronym", s["name"])
            out[value] = _segment(value, s["name"], acronym, s.get("rgb_triplet"), id_path)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: a structure lacks id or name ({exc})") from None
    return out


def _segments_from_csv(path: Path) -> dict[int, Segment]:
    out: dict[int, Segment] = {}
    value_of: dict[int, int] = {}
    rows = []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                ident = int(row["identifier"])
                value = int(row.get("annotation_value") or ident)
                value_of[ident] = value
                rows.append((ident, value, row))
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the terminology ({exc})") from None
    for _ident, value, row in rows:
        hexa = (row.get("color_hex_triplet") or "").strip().lstrip("#")
        rgb = [int(hexa[n : n + 2], 16) for n in (0, 2, 4)] if len(hexa) == 6 else None
        ids = [int(v) for v in re.findall(r"\d+", row.get("root_identifier_path") or "")]
        id_path = [value_of.get(v, v) for v in ids] or [value]
        out[value] = _segment(value, row["name"], row.get("abbreviation") or row["name"], rgb,
                              id_path)  # fmt: skip
    return out

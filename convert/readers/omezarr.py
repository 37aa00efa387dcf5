"""OME-Zarr (OME-NGFF 0.4 and 0.5) label images: ``image.ome.zarr/labels/cells``.

A label image is a multiscale group: ``multiscales[0]`` lists its ``axes`` (time and channel
axes first, then three space axes, slowest first) and its ``datasets``, one pyramid level each,
finest first, each with ``coordinateTransformations`` (a ``scale`` and optionally a
``translation``) in the axes' units; a multiscale-wide transformation may follow. Colours come
from ``image-label`` (``colors``: ``label-value`` and ``rgba`` 0..255), names from its
``properties`` (``name`` or ``class``) when present.

World coordinates: voxel (i, j, k) of the chosen level (i the last, fastest array axis) is at
``scale * index + translation`` in mm, the index axes along world x, y, z. Where the axes carry
anatomical orientations (BrainGlobe's version 3 atlases) they are used instead: see
:func:`.brainglobe.anatomical_direction`.

The voxels are not read here: the field's ``labels`` is a :class:`~..chunked.ChunkedLabels`
that the converter reads chunk by chunk. A t axis of several entries is a label field over
time (:func:`omezarr_time`): the converter reads it a time point at a time (convert/series).

An OME-Zarr image (``image.ome.zarr``: intensities in its own ``multiscales``, label images in
its ``labels/`` group) given instead of one of its label images is refused, naming them
(:func:`label_images`, :func:`image_message`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..colors import rgb255_to_unit
from ..errors import ArgumentError, InputError
from ..grids.chunked import ChunkedLabels
from ..labelfield import Segment
from ._common import READING, Peak, Raw, check_fits_memory
from .zarrio import group_attributes, is_zarr_group, open_array

#: The default level is the finest whose label array (voxels x bytes per voxel) fits this.
BUDGET_ENV = "LABEL_VOLUMES_LEVEL_BUDGET_GB"
DEFAULT_BUDGET_GB = 4.0

#: Length units NGFF names (UDUNITS-2) in millimetres.
UNITS_MM = {
    "angstrom": 1e-7, "nanometer": 1e-6, "micrometer": 1e-3, "micron": 1e-3,
    "millimeter": 1.0, "centimeter": 10.0, "meter": 1e3,
}  # fmt: skip

#: Anatomical axis orientations (NGFF RFC 4, as BrainGlobe writes them): world RAS direction.
ANATOMICAL = {
    "left-to-right": (1, 0, 0), "right-to-left": (-1, 0, 0),
    "posterior-to-anterior": (0, 1, 0), "anterior-to-posterior": (0, -1, 0),
    "inferior-to-superior": (0, 0, 1), "superior-to-inferior": (0, 0, -1),
}  # fmt: skip


def is_omezarr(path: Path) -> bool:
    """Whether ``path`` is an OME-Zarr multiscale group (a label image or an image)."""
    return path.is_dir() and is_zarr_group(path) and "multiscales" in group_attributes(path)


def label_images(path: Path) -> list[str]:
    """The label images of an OME-Zarr image: those its ``labels/`` group lists (NGFF
    ``labels``), else the multiscale groups found there; empty where it has none."""
    group = path / "labels"
    if not group.is_dir():
        return []
    listed = group_attributes(group).get("labels") if is_zarr_group(group) else None
    if isinstance(listed, list) and listed:
        return [str(name) for name in listed]
    return sorted(p.name for p in group.iterdir() if is_omezarr(p))


def image_message(path: Path, names: list[str]) -> str:
    """The one line refusing an OME-Zarr image given where one of its label images is meant."""
    return (
        f"{path} is an OME-Zarr image, not a label image: pick one of its labels/: "
        f"{', '.join(names)}"
    )


def budget_bytes() -> int:
    """The memory budget for the default pyramid level (``$LABEL_VOLUMES_LEVEL_BUDGET_GB``)."""
    text = os.environ.get(BUDGET_ENV, "")
    try:
        gb = float(text) if text.strip() else DEFAULT_BUDGET_GB
    except ValueError:
        raise ArgumentError(f"${BUDGET_ENV}={text!r} is not a number of GB") from None
    return int(gb * 1e9)


def read_omezarr(
    path: Path,
    *,
    level: int | None = None,
    voxel_size: float | None = None,
    peak: Peak = READING,
    level_option: bool = True,
    time_axis: bool = False,
) -> Raw:
    """Read an OME-Zarr label image's metadata and open the chosen pyramid level lazily,
    refusing a level whose working set (:func:`check_slab_fits`) does not fit in memory;
    ``level_option``: whether the user can choose another level (``--level``); ``time_axis``:
    the t axis may hold several time points (the labels are time point 0's; convert/series
    reads the others)."""
    attrs = group_attributes(path)
    if "multiscales" not in attrs:
        labels = attrs.get("labels")
        hint = f": give one of its label images ({', '.join(labels)})" if labels else ""
        raise InputError(f"{path} is a Zarr group without multiscales{hint}")
    names = label_images(path)
    if names:  # the image itself (intensities), not one of its label images
        raise InputError(image_message(path, names))
    ms = attrs["multiscales"][0]
    axes = [a if isinstance(a, dict) else {"name": a, "type": "space"} for a in ms["axes"]]
    space = [n for n, a in enumerate(axes) if a.get("type") == "space"]
    if len(space) != 3 or space != list(range(len(axes) - 3, len(axes))):
        raise InputError(f"{path}: needs three space axes last, got {[a['name'] for a in axes]}")
    to_mm = [_unit_mm(a.get("unit"), path) for a in axes[-3:]]
    levels = []
    for d in ms["datasets"]:
        scale, shift = _transform(d.get("coordinateTransformations"), len(axes))
        outer_scale, outer_shift = _transform(ms.get("coordinateTransformations"), len(axes))
        scale = scale * outer_scale
        shift = shift * outer_scale + outer_shift
        levels.append((d["path"], scale[-3:] * to_mm, shift[-3:] * to_mm))
    arrays = [open_array(path / p) for p, _, _ in levels]
    chosen, note = _choose_level(arrays, [s for _, s, _ in levels], level, voxel_size, path)
    array = arrays[chosen]
    sizes = [*tuple(array.shape), *tuple(array.chunks)]
    if len(array.shape) != len(axes) or not all(isinstance(n, int) and n > 0 for n in sizes):
        raise InputError(
            f"{path}: its array's shape {tuple(array.shape)} and chunks {tuple(array.chunks)} "
            f"must be positive whole numbers, one per axis ({len(axes)})"
        )
    stored = math.prod(int(n) for n in array.shape) * np.dtype(array.dtype).itemsize
    if stored > MAX_ARRAY_BYTES:
        raise InputError(
            f"{path}: its array claims {stored / 1e12:.3g} TB ({tuple(array.shape)} voxels), "
            f"beyond the {MAX_ARRAY_BYTES / 1e15:g} PB any label image here can be (a damaged "
            ".zarray?)"
        )
    for n, a in enumerate(axes[:-3]):
        if int(array.shape[n]) != 1 and not (time_axis and n == _time_index(axes)):
            raise InputError(f"{path}: the {a['name']} axis has {array.shape[n]} entries, not 1")
    check_slab_fits(path, array, chosen, peak, level_option)
    _, scale_kji, shift_kji = levels[chosen]
    spacing = scale_kji[::-1]  # i is the last (fastest) array axis
    direction = _direction(axes[-3:])
    origin = direction @ shift_kji[::-1]  # translation is along the index axes
    labels = ChunkedLabels(array, prefix=(0,) * (len(axes) - 3), name=str(path))
    return Raw(labels, spacing, origin, direction, _space(axes), _segments(attrs), [note])


#: A label image's stored size at most (bytes): 1 PB, far beyond what converts in a day.
MAX_ARRAY_BYTES = 10**15


def check_slab_fits(path: Path, array: Any, level: int, peak: Peak, level_option: bool) -> None:
    """Refuse a pyramid level whose working set exceeds the memory available: the converter and
    the meshes read it a slab of chunks at a time (``ChunkedLabels.slabs``: every chunk of
    one chunk row along k), and each chunk is sorted once (``np.unique``: a copy and its
    booleans). Measured (256^3 uint16, 38 % labelled, whole ``convert``): chunks of 64^3
    peak at 157 MB; chunks of 256 x 64 x 64 (a slab the whole volume) 247 MB; one chunk the
    whole volume 664 MB, as the labelled voxels of a chunk each take about 90 B while it is
    grouped: the estimate counts the slab and the sort (a lower bound, the labelled voxels
    unknown before reading)."""
    nk, nj, ni = (int(n) for n in array.shape[-3:])
    ck, cj, ci = (int(n) for n in tuple(array.chunks)[-3:])
    slab = ni * nj * min(ck, nk)
    chunk = min(ci, ni) * min(cj, nj) * min(ck, nk)
    dtype = np.dtype(array.dtype)
    advice = "use a larger machine, or a copy with thinner chunks along z"
    if level_option:
        advice = "choose a coarser pyramid level (--level, --voxel-size), or " + advice
    check_fits_memory(
        path,
        slab,
        dtype,
        Peak(peak.doing),
        reading=dtype.itemsize * (1 + chunk / slab) + chunk / slab,
        claim=f"pyramid level {level} is read in slabs of chunks of",
        advice=advice,
    )


def _unit_mm(unit: Any, path: Path) -> float:
    if unit is None:
        return UNITS_MM["micrometer"]
    factor = UNITS_MM.get(str(unit).lower())
    if factor is None:
        raise InputError(f"{path}: unknown length unit {unit!r} ({', '.join(UNITS_MM)})")
    return factor


def _transform(items: Any, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    scale, shift = np.ones(ndim), np.zeros(ndim)
    for t in items or []:
        if t.get("type") == "scale":
            scale = scale * np.asarray(t["scale"], dtype=float)
        elif t.get("type") == "translation":
            shift = shift + np.asarray(t["translation"], dtype=float)
    return scale, shift


def _choose_level(
    arrays: list[Any], scales: list[np.ndarray], level: int | None, size: float | None, path: Path
) -> tuple[int, str]:
    """The pyramid level to read and the line saying which and why."""

    def says(n: int, why: str) -> str:
        shape = "x".join(str(v) for v in reversed(arrays[n].shape[-3:]))
        mm = ", ".join(f"{s:g}" for s in reversed(scales[n]))
        return f"{path.name}: pyramid level {n} of {len(arrays)} ({shape} voxels of {mm} mm), {why}"

    if level is not None and size is not None:
        raise ArgumentError("--level and --voxel-size choose the same thing: give one")
    if level is not None:
        if not 0 <= level < len(arrays):
            raise ArgumentError(f"--level {level}: {path.name} has levels 0 to {len(arrays) - 1}")
        return level, says(level, "as asked (--level)")
    if size is not None:
        if not size > 0:
            raise ArgumentError(f"--voxel-size {size}: must be a positive number of mm")
        fits = [n for n, s in enumerate(scales) if float(np.max(s)) <= size * (1 + 1e-6)]
        if not fits:
            return 0, says(0, f"no level is as fine as --voxel-size {size:g} mm: using the finest")
        n = fits[-1]
        return n, says(n, f"the coarsest with voxels of at most {size:g} mm (--voxel-size)")
    budget = budget_bytes()
    for n, a in enumerate(arrays):
        if int(np.prod(a.shape[-3:])) * np.dtype(a.dtype).itemsize <= budget:
            why = f"the finest that fits the {budget / 1e9:g} GB budget (${BUDGET_ENV})"
            return n, says(n, why + "; choose another with --level or --voxel-size")
    return len(arrays) - 1, says(len(arrays) - 1, "the coarsest (none fits the budget)")


#: Time units NGFF names (UDUNITS-2) in seconds.
UNITS_S = {
    "nanosecond": 1e-9, "microsecond": 1e-6, "millisecond": 1e-3, "second": 1.0,
    "minute": 60.0, "hour": 3600.0, "day": 86400.0,
}  # fmt: skip


@dataclass(frozen=True)
class ZarrTime:
    """The t axis of an OME-Zarr label image: where it is among the axes, its time points and
    the step between them."""

    axis: int
    count: int
    #: Seconds between time points (the axis' scale in its unit), or None where the axis has
    #: no time unit this reader knows.
    step: float | None
    #: How the step was read, for the note line (``its t axis: 30 second``).
    said: str


def _time_index(axes: list[dict[str, Any]]) -> int | None:
    """The index of the time axis (type ``time``, or named ``t``) before the space axes."""
    found = [n for n, a in enumerate(axes[:-3]) if a.get("type") == "time" or a.get("name") == "t"]
    return found[0] if found else None


def omezarr_time(path: Path) -> ZarrTime | None:
    """The t axis of an OME-Zarr label image from its metadata (its finest level's shape and
    scale), or None where it has none (or no multiscales: the reader says what it is)."""
    attrs = group_attributes(path)
    if "multiscales" not in attrs:
        return None
    ms = attrs["multiscales"][0]
    axes = [a if isinstance(a, dict) else {"name": a, "type": "space"} for a in ms["axes"]]
    n = _time_index(axes)
    if n is None or len(axes) < 4:
        return None
    first = ms["datasets"][0]
    shape = tuple(open_array(path / first["path"]).shape)
    if len(shape) != len(axes):
        return None  # the reader refuses it, in its words
    scale = _transform(first.get("coordinateTransformations"), len(axes))[0]
    scale = scale * _transform(ms.get("coordinateTransformations"), len(axes))[0]
    unit = axes[n].get("unit")
    factor = UNITS_S.get(str(unit).lower()) if unit is not None else None
    if factor is None:
        said = f"its {axes[n].get('name', 't')} axis has " + (
            f"the unit {unit!r}, not a time unit known here" if unit else "no unit"
        )
        return ZarrTime(n, int(shape[n]), None, said)
    step = float(scale[n]) * factor
    if not (math.isfinite(step) and step > 0):
        return ZarrTime(n, int(shape[n]), None, f"its t axis' scale {scale[n]:g} is no time step")
    return ZarrTime(n, int(shape[n]), step, f"its t axis: {scale[n]:g} {unit}")


def _direction(axes: list[dict[str, Any]]) -> np.ndarray:
    """Columns: the world directions of index axes i, j, k (the reversed array axes)."""
    orient = [(a.get("orientation") or {}).get("value") for a in axes]
    if all(o in ANATOMICAL for o in orient):
        cols = [ANATOMICAL[o] for o in reversed(orient)]
        return np.array(cols, dtype=float).T
    return np.eye(3)


def _space(axes: list[dict[str, Any]]) -> str:
    orient = [(a.get("orientation") or {}).get("value") for a in axes]
    return "RAS" if all(o in ANATOMICAL for o in orient) else "unknown"


def _segments(attrs: dict[str, Any]) -> dict[int, Segment]:
    """Names and colours from ``image-label`` (label 0, the background, skipped)."""
    info = attrs.get("image-label") or {}
    names: dict[int, str] = {}
    for p in info.get("properties") or []:
        value = p.get("label-value")
        name = p.get("name", p.get("class"))
        if isinstance(value, int) and name is not None:
            names[value] = str(name)
    segments: dict[int, Segment] = {}
    for c in info.get("colors") or []:
        value, rgba = c.get("label-value"), c.get("rgba")
        if isinstance(value, int) and value != 0 and rgba is not None and len(rgba) >= 3:
            color = rgb255_to_unit(*(float(v) for v in rgba[:3]))
            segments[value] = Segment(names.get(value, f"label_{value}"), color)
    for value, name in names.items():
        if value != 0 and value not in segments:
            segments[value] = Segment(name)
    return segments

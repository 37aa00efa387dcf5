"""Label images too large to hold: read chunk by chunk, grouped by label with bounded memory.

The in-memory path (:func:`.density.group_voxels`) sorts every non-zero voxel of the whole volume
at once. Here an array on disk (OME-Zarr) is read twice, one chunk at a time, in slabs of
chunks along the slowest index axis k:

1. :func:`survey` counts every label and notes the last slab it occurs in;
2. :func:`group_chunked` collects each label's voxels (flat indices into the whole volume) from
   the chunks that hold it and hands the label on as soon as its last slab is read.

Peak memory is one chunk plus the voxel indices of the labels whose slabs are being read
(8 bytes per voxel), not the whole volume: a structure is held only while it is open.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InputError
from .density import LabelVoxels

LABEL_MAX = 2**32 - 1


@dataclass(frozen=True)
class ChunkedLabels:
    """A 3D label array on disk, indexed [i, j, k] like ``LabelField.labels``.

    ``array`` is sliced ``array[(*prefix, k, j, i)]``: its last three axes are space, slowest
    (k) first, as OME-Zarr stores them; ``prefix`` picks index 0 of leading time/channel axes.
    ``reversed_axis`` is the index axis read backwards (see ``LabelField.right_handed``).
    """

    array: Any
    prefix: tuple[int, ...] = ()
    reversed_axis: int | None = None
    name: str = ""

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxel counts along i, j, k."""
        nk, nj, ni = (int(n) for n in self.array.shape[-3:])
        return ni, nj, nk

    @property
    def dtype(self) -> np.dtype:
        """The stored integer type."""
        return np.dtype(self.array.dtype)

    @property
    def chunk_shape(self) -> tuple[int, int, int]:
        """Chunk edge lengths along i, j, k."""
        ck, cj, ci = (int(n) for n in tuple(self.array.chunks)[-3:])
        return ci, cj, ck

    @property
    def nbytes(self) -> int:
        """What the whole array would take in memory."""
        return int(np.prod(self.shape)) * self.dtype.itemsize

    def reversed(self, axis: int) -> ChunkedLabels:
        """The same array read with index axis ``axis`` reversed."""
        return replace(self, reversed_axis=axis)

    def slabs(self) -> Iterator[list[tuple[tuple[int, int, int], np.ndarray]]]:
        """Per slab of chunks along k (in increasing k): [(origin ijk, block [i, j, k])]."""
        ni, nj, nk = self.shape
        ci, cj, ck = self.chunk_shape
        for k0 in range(0, nk, ck):
            slab = []
            for j0 in range(0, nj, cj):
                for i0 in range(0, ni, ci):
                    key = (*self.prefix, slice(k0, min(k0 + ck, nk)),
                           slice(j0, min(j0 + cj, nj)), slice(i0, min(i0 + ci, ni)))  # fmt: skip
                    raw = _read_chunk(self.array, key, self.name, (i0, j0, k0))
                    block = _as_labels(raw, self.name)
                    slab.append(((i0, j0, k0), block.transpose(2, 1, 0)))
            yield slab


def _read_chunk(array: object, key: tuple, name: str, ijk: tuple[int, int, int]) -> np.ndarray:
    """One chunk's values; InputError naming the chunk where its stored bytes are damaged
    (the codecs' RuntimeError, ValueError or OSError)."""
    try:
        return np.asarray(array[key])  # type: ignore[index]
    except (RuntimeError, ValueError, OSError, EOFError, KeyError, zlib.error) as exc:
        raise InputError(f"{name}: cannot read the chunk at voxel {ijk} ({exc})") from None


def _as_labels(raw: np.ndarray, name: str) -> np.ndarray:
    """A chunk's values as an unsigned integer array; InputError for non-label values."""
    if not raw.dtype.isnative:
        raw = raw.astype(raw.dtype.newbyteorder("="))
    if raw.dtype.kind == "b":
        return raw.view(np.uint8)
    if raw.dtype.kind not in "iu":
        raise InputError(f"{name}: {raw.dtype} voxels are not label values")
    if raw.dtype.itemsize > 4 or raw.dtype.kind == "i":
        if raw.size and (int(raw.min()) < 0 or int(raw.max()) > LABEL_MAX):
            raise InputError(f"{name}: label values outside 0 .. {LABEL_MAX}")
        if raw.dtype.itemsize > 4:
            raw = raw.astype(np.uint32)
    return raw


@dataclass
class Survey:
    """Every label of a chunked array: counts and the last slab each occurs in."""

    labels: np.ndarray
    counts: np.ndarray
    last_slab: np.ndarray

    def count(self, label: int) -> int:
        """The voxel count of one label."""
        return int(self.counts[np.searchsorted(self.labels, label)])


def survey(labels: ChunkedLabels) -> Survey:
    """Pass 1: count the voxels of every non-zero label, chunk by chunk."""
    found: dict[int, list] = {}
    for s, slab in enumerate(labels.slabs()):
        values, counts = [], []
        for _, block in slab:
            v, c = np.unique(block, return_counts=True)
            values.append(v)
            counts.append(c)
        if not values:
            continue
        v = np.concatenate(values)
        c = np.concatenate(counts)
        order = np.argsort(v, kind="stable")
        v, c = v[order], c[order]
        starts = np.concatenate(([0], np.flatnonzero(np.diff(v)) + 1))
        for value, total in zip(v[starts].tolist(), np.add.reduceat(c, starts).tolist(),
                                strict=True):  # fmt: skip
            if value == 0:
                continue
            entry = found.setdefault(value, [0, s])
            entry[0] += total
            entry[1] = s
    keys = np.array(sorted(found), dtype=np.int64)
    return Survey(
        keys,
        np.array([found[k][0] for k in keys.tolist()], dtype=np.int64),
        np.array([found[k][1] for k in keys.tolist()], dtype=np.int64),
    )


def group_chunked(
    labels: ChunkedLabels, found: Survey, wanted: set[int] | None = None
) -> Iterator[LabelVoxels]:
    """Pass 2: yield each label with its voxels as soon as its last slab is read.

    Flat indices are ``i + ni * (j + nj * k)`` in the (possibly reversed) index frame, as
    :func:`.density.group_voxels` gives them; labels come in the order they complete.
    """
    ni, nj, nk = labels.shape
    closing: dict[int, list[int]] = {}
    for label, last in zip(found.labels.tolist(), found.last_slab.tolist(), strict=True):
        if wanted is None or label in wanted:
            closing.setdefault(last, []).append(label)
    keep = None if wanted is None else np.array(sorted(wanted), dtype=np.int64)
    open_: dict[int, list[np.ndarray]] = {}
    for s, slab in enumerate(labels.slabs()):
        for (i0, j0, k0), block in slab:
            # block is a [i, j, k] view of a C-ordered (k, j, i) chunk: ravel it as stored
            stored = block.transpose(2, 1, 0)
            local = np.flatnonzero(stored)
            if not local.size:
                continue
            values = stored.ravel()[local]
            if keep is not None:
                mask = np.isin(values, keep)
                local, values = local[mask], values[mask]
                if not values.size:
                    continue
            di, dj = stored.shape[2], stored.shape[1]
            kk, rem = np.divmod(local, di * dj)
            jj, ii = np.divmod(rem, di)
            ijk = [ii + i0, jj + j0, kk + k0]
            axis = labels.reversed_axis
            if axis is not None:
                ijk[axis] = (ni, nj, nk)[axis] - 1 - ijk[axis]
            flat = ijk[0] + ni * (ijk[1] + nj * ijk[2])
            order = np.argsort(values, kind="stable")
            values, flat = values[order], flat[order]
            starts = np.concatenate(([0], np.flatnonzero(np.diff(values)) + 1, [values.size]))
            for a, b in zip(starts[:-1].tolist(), starts[1:].tolist(), strict=True):
                open_.setdefault(int(values[a]), []).append(flat[a:b])
        for label in closing.get(s, []):
            pieces = open_.pop(label, [])
            if pieces:
                yield LabelVoxels(label, np.concatenate(pieces) if len(pieces) > 1 else pieces[0])

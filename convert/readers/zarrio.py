"""Open Zarr groups and arrays of either format (2 and 3) with whichever ``zarr`` is installed.

``zarr`` is a runtime dependency of the converter for OME-Zarr (pinned per Python in
pyproject.toml: zarr 2.18 beside bpy 5.0's numpy 1.26, zarr 3 beside numpy 2). zarr 2 cannot
read the Zarr format 3 that OME-Zarr 0.5 (and BrainGlobe's version 3 atlases) use, so under zarr
2 a format-3 array is read here, chunk by chunk, for the codecs those writers use: ``bytes``
followed by ``zstd``, ``gzip`` or ``blosc`` (decoded by numcodecs, which zarr 2 brings). Sharded
arrays then need zarr 3 (Python 3.13).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

#: What to do when zarr is missing.
INSTALL_HINT = (
    "reading OME-Zarr needs the 'zarr' package: pip install 'zarr>=2.18,<3' (Python 3.11, "
    "beside bpy 5.0) or 'zarr>=3' (Python 3.13)"
)


def _zarr() -> Any:
    try:
        import zarr
    except ImportError:
        raise InputError(INSTALL_HINT) from None
    return zarr


def zarr_major() -> int:
    """The installed zarr's major version (InputError with the install hint when missing)."""
    return int(str(_zarr().__version__).split(".")[0])


def group_attributes(path: Path) -> dict[str, Any]:
    """A Zarr group's attributes from its metadata file (format 3 ``zarr.json`` or format 2
    ``.zattrs``); OME-Zarr 0.5 keeps its metadata under ``ome``, which is merged in."""
    v3 = path / "zarr.json"
    if v3.is_file():
        meta = _json(v3)
        attrs = dict(meta.get("attributes") or {})
        attrs.update(attrs.pop("ome", None) or {})
        return attrs
    v2 = path / ".zattrs"
    return _json(v2) if v2.is_file() else {}


def is_zarr_group(path: Path) -> bool:
    """Whether ``path`` is a folder holding Zarr group metadata of either format."""
    return (path / "zarr.json").is_file() or (path / ".zattrs").is_file()


def open_array(path: Path) -> Any:
    """A Zarr array (read-only) with ``shape``, ``dtype``, ``chunks`` and slicing."""
    if (path / "zarr.json").is_file() and zarr_major() < 3:
        return V3Array(path)
    zarr = _zarr()
    try:
        return zarr.open_array(str(path), mode="r")
    except Exception as exc:  # zarr raises many kinds for a damaged store
        raise InputError(f"{path}: cannot open the Zarr array ({exc})") from None


def _json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: not a JSON object")
    return data


class V3Array:
    """A Zarr format 3 array read without zarr 3: regular chunks, ``bytes`` + one compressor."""

    def __init__(self, path: Path):
        meta = _json(path / "zarr.json")
        self.path = path
        try:
            self.shape = tuple(int(n) for n in meta["shape"])
            self.chunks = tuple(int(n) for n in meta["chunk_grid"]["configuration"]["chunk_shape"])
            codecs = list(meta.get("codecs") or [])
            name = meta["data_type"]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}/zarr.json: incomplete array metadata ({exc})") from None
        encoding = meta.get("chunk_key_encoding") or {"name": "default"}
        config = encoding.get("configuration") or {}
        self._v2_keys = encoding.get("name") == "v2"
        self._sep = config.get("separator", "." if self._v2_keys else "/")
        self.fill_value = meta.get("fill_value") or 0
        endian = "<"
        self._decoders = []
        for codec in codecs:
            kind = codec.get("name")
            if kind == "bytes":
                endian = ">" if (codec.get("configuration") or {}).get("endian") == "big" else "<"
            elif kind in ("zstd", "gzip", "blosc"):
                import numcodecs

                self._decoders.append(
                    {"zstd": numcodecs.Zstd, "gzip": numcodecs.GZip, "blosc": numcodecs.Blosc}[
                        kind
                    ]()
                )
            else:
                raise InputError(
                    f"{path}: the Zarr codec {kind!r} needs zarr 3 (Python 3.13): pip install "
                    "'zarr>=3'"
                )
        try:
            self.dtype = np.dtype(name).newbyteorder(endian)
        except TypeError:
            raise InputError(f"{path}: Zarr data type {name!r} is not a label type") from None

    def _chunk(self, index: tuple[int, ...]) -> np.ndarray:
        parts = [str(i) for i in index]
        key = self._sep.join(parts) if self._v2_keys else self._sep.join(["c", *parts])
        file = self.path / key
        shape = self.chunks
        if not file.is_file():
            return np.full(shape, self.fill_value, dtype=self.dtype)
        data: Any = file.read_bytes()
        for decoder in reversed(self._decoders):
            data = decoder.decode(data)
        flat = np.frombuffer(bytes(data), dtype=self.dtype)
        if flat.size != int(np.prod(shape)):
            raise InputError(f"{file}: the chunk holds {flat.size} values, not {np.prod(shape)}")
        return flat.reshape(shape)

    def __getitem__(self, key: tuple[slice | int, ...]) -> np.ndarray:
        """Basic slicing (integers and step-1 slices), assembled from the chunks it touches."""
        ranges = []
        for axis, k in enumerate(key):
            if isinstance(k, slice):
                lo, hi, _ = k.indices(self.shape[axis])
            else:
                lo, hi = int(k), int(k) + 1
            ranges.append((lo, hi))
        out = np.empty([hi - lo for lo, hi in ranges], dtype=self.dtype.newbyteorder("="))
        first = [lo // c for (lo, _), c in zip(ranges, self.chunks, strict=True)]
        last = [(hi - 1) // c for (_, hi), c in zip(ranges, self.chunks, strict=True)]
        for index in np.ndindex(*[b - a + 1 for a, b in zip(first, last, strict=True)]):
            cidx = tuple(a + i for a, i in zip(first, index, strict=True))
            chunk = self._chunk(cidx)
            src, dst = [], []
            for (lo, hi), c, n in zip(ranges, self.chunks, cidx, strict=True):
                a, b = max(lo, n * c), min(hi, (n + 1) * c)
                src.append(slice(a - n * c, b - n * c))
                dst.append(slice(a - lo, b - lo))
            out[tuple(dst)] = chunk[tuple(src)]
        drop = tuple(0 if not isinstance(k, slice) else slice(None) for k in key)
        return out[drop]

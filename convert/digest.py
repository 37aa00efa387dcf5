"""The digest of a conversion's source, recorded in atlas.json (``source.sha256``) and keying
the render cache: a file's bytes, a folder's files, a time series' files."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

#: Digests already read in this process, by (file, size, modification time): a render keys
#: the cache by its source's content several times (the selector check, the cache lookup,
#: the conversion), and a BrainGlobe or OME-Zarr source is gigabytes of files.
_DIGESTS: dict[tuple[str, int, int], str] = {}


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes; of a folder (BrainGlobe, OME-Zarr), of every file's
    relative path and bytes. A file unchanged since it was last read here is not read again."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        for p in sorted(q for q in path.rglob("*") if q.is_file()):
            h.update(p.relative_to(path).as_posix().encode() + b"\0")
            h.update(file_sha256(p).encode())
        return h.hexdigest()
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 22), b""):
                h.update(chunk)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def files_sha256(paths: Sequence[Path]) -> str:
    """Hex sha256 of files in order (a series of label fields): of each one's name and digest;
    of a single path, its :func:`file_sha256`."""
    if len(paths) == 1:
        return file_sha256(paths[0])
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).name.encode() + b"\0")
        h.update(file_sha256(p).encode())
    return h.hexdigest()

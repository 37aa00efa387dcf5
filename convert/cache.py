"""The render cache: label fields loaded directly are converted once into a folder of their own.

A cache folder is keyed by the content of the label field and the colour table, the smoothing
and the manifest's schema version (:func:`cache_folder`). Its modification time is its last
use: :func:`cached_conversion` touches it on every use. After each conversion into the cache
the least recently used folders are removed until the cache fits its cap
(``$LABEL_VOLUMES_CACHE_MAX_GB``, default :data:`DEFAULT_MAX_GB`; ``0`` turns the cap off);
the folder just made is never removed. ``label-volumes cache list|clear`` shows and empties it.

Only folders holding an ``atlas.json`` (and leftovers of interrupted conversions) are ever
removed, so a cache root pointed at a folder of other files loses nothing else. No bpy here.
"""

from __future__ import annotations

import contextlib
import hashlib

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None  # type: ignore[assignment]
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from .errors import ArgumentError, InputError
from .grids.combine import COMBINED_DIR
from .grids.smoothing import DEFAULT_SMOOTH
from .manifest import MANIFEST_NAME, SCHEMA_VERSION, is_atlas_folder
from .progress import Say, terminal_progress

CACHE_ENV = "LABEL_VOLUMES_CACHE"
CAP_ENV = "LABEL_VOLUMES_CACHE_MAX_GB"
#: The cap when $LABEL_VOLUMES_CACHE_MAX_GB is unset: about 100 seed-sized atlases (43 MB each).
DEFAULT_MAX_GB = 5.0
#: Leftovers of interrupted conversions (atomic_folder's temporary siblings) older than this are
#: removed with the cache; younger ones may belong to a conversion that is still running.
LEFTOVER_AGE_S = 24 * 3600.0
DAY_S = 24 * 3600.0


@dataclass(frozen=True)
class CacheEntry:
    """One converted atlas in the cache."""

    folder: Path
    #: The label field it was converted from, as its manifest records it ("" where unreadable).
    source: str
    bytes: int
    #: Seconds since the epoch of the last use (the folder's modification time).
    last_used: float


def cache_root() -> Path:
    """Where label fields loaded directly are converted: $LABEL_VOLUMES_CACHE or the user cache."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "label-volumes" / "atlases"


def cache_folder(
    source: Path,
    colors: Path | None = None,
    smooth: float | None = None,
    labels: Iterable[int] | None = None,
) -> Path:
    """The cache folder of a label field: keyed by the content of the file and the colour
    table, the smoothing (rounded to 6 digits, so a float property's 0.6000000238 is 0.6), the
    labels chosen (``--labels``; None: all, the same key as before) and the manifest's schema
    version (so that a cache an older converter wrote is never reused).
    """
    from .digest import file_sha256
    from .readers import stem

    source = Path(source)
    if not source.exists():
        raise InputError(f"label field not found: {source}")
    smooth = DEFAULT_SMOOTH if smooth is None else float(smooth)
    key = hashlib.sha256()
    key.update(file_sha256(source).encode())
    if colors is not None:
        if not Path(colors).is_file():
            raise InputError(f"colour table not found: {colors}")
        key.update(file_sha256(Path(colors)).encode())
    key.update(f"smooth={smooth:.6g};schema={SCHEMA_VERSION}".encode())
    if labels is not None:
        key.update(f";labels={','.join(map(str, sorted(set(labels))))}".encode())
    return cache_root() / f"{stem(source)}-{key.hexdigest()[:16]}"


def cached_conversion(
    source: Path,
    colors: Path | None = None,
    smooth: float | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> Path:
    """Convert ``source`` into its cache folder unless it is there already; return the folder.

    Marks the folder as just used, and after a conversion applies the cache's cap.
    """
    from .pipeline import ConvertOptions, convert

    smooth = DEFAULT_SMOOTH if smooth is None else float(smooth)
    folder = cache_folder(source, colors, smooth)
    max_bytes()  # a bad $LABEL_VOLUMES_CACHE_MAX_GB is refused before, not after, converting
    converted = False
    if not is_atlas_folder(folder):
        with conversion_lock(folder):  # another process converting it: wait, then use its
            converted = not is_atlas_folder(folder)
            if converted:
                options = ConvertOptions(colors=colors, smooth=smooth, force=True)
                kwargs = {"progress": progress} if progress is not None else {}
                convert(source, folder, options, **kwargs)
    record_use(folder, converted=converted)
    return folder


class ConversionLock:
    """The lock on converting into the cache folder ``folder``: an exclusive ``flock`` on a
    hidden file beside it. Two renders (or a render and the panel's import) of one new label
    field at once then convert it once; the second finds the first's folder instead of
    replacing it while the first loads it. The lock file goes when it is released (one left by
    a killed process goes with ``cache clear``). Where ``fcntl`` is missing (Windows): no lock.
    """

    def __init__(self, folder: Path) -> None:
        self.path = folder.parent / f".{folder.name}.lock"
        self._fh = None

    def acquire(self, wait: bool = True) -> bool:
        """Take the lock, waiting for another process to let it go (``wait``) or not: returns
        whether it is held now."""
        if self._fh is not None:
            return True
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (held until release)
        if fcntl is not None:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # held by another process (LOCK_NB)
                fh.close()
                return False
        self._fh = fh
        return True

    def release(self) -> None:
        """Let the lock go (nothing where it is not held). The file goes first, so that a
        process still waiting finds the folder made."""
        if self._fh is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        if fcntl is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
        self._fh.close()
        self._fh = None


@contextlib.contextmanager
def conversion_lock(folder: Path) -> Iterator[None]:
    """Within the block, no other process converts into the cache folder ``folder``
    (:class:`ConversionLock`, waited for)."""
    lock = ConversionLock(folder)
    lock.acquire()
    try:
        yield
    finally:
        lock.release()


def convert_into_cache(source: Path, colors: Path | None, say: Say) -> Path:
    """The cache folder of the label field ``source``, converted first where it is not there
    yet (once per file), saying so in one line, with a progress bar on a terminal.

    The line is said at the conversion's first step, which comes once the field is read and
    has passed the readers' checks and the intensity-image check (:mod:`.labelcheck`): a field
    that is refused is refused in one line, without a word about converting it.
    """
    folder = cache_folder(source, colors)
    if not is_atlas_folder(folder):
        bar = terminal_progress("converting")
        said: list[bool] = []

        def progress(done: int, total: int, what: str) -> None:
            if not said:
                said.append(True)
                say(f"converting {source.name} into the cache {folder} (once per file)")
            bar(done, total, what)

        cached_conversion(source, colors, progress=progress)
    else:
        record_use(folder)  # a render counts as a use: the cap and --older-than keep it
    return folder


def record_use(folder: Path, converted: bool = False) -> None:
    """Mark a cache folder as just used; after a conversion (``converted``), apply the cap.

    For callers that convert into :func:`cache_folder` themselves (step by step).
    """
    os.utime(folder)
    if converted:
        prune(keep=[folder])


def max_bytes() -> int | None:
    """The cache's cap in bytes from $LABEL_VOLUMES_CACHE_MAX_GB (None: no cap)."""
    text = os.environ.get(CAP_ENV, "").strip()
    try:
        gb = float(text) if text else DEFAULT_MAX_GB
    except ValueError:
        gb = math.nan
    if not math.isfinite(gb) or gb < 0:
        raise ArgumentError(f"${CAP_ENV}: {text!r} is not a size in GB (0 turns the cap off)")
    return None if gb == 0 else int(gb * 1e9)


def entries(root: Path | None = None) -> list[CacheEntry]:
    """The atlases in the cache, most recently used first."""
    root = cache_root() if root is None else Path(root)
    if not root.is_dir():
        return []
    found = [_entry(p) for p in root.iterdir() if not p.is_symlink() and is_atlas_folder(p)]
    return sorted(found, key=lambda e: -e.last_used)


def prune(
    limit: int | None = None, keep: Iterable[Path] = (), root: Path | None = None
) -> list[CacheEntry]:
    """Remove least recently used atlases until the cache holds at most ``limit`` bytes
    (default :func:`max_bytes`); never those in ``keep``. Returns the removed entries."""
    limit = max_bytes() if limit is None else limit
    removed = _remove_leftovers(root)
    if limit is None:
        return removed
    kept = {Path(k).resolve() for k in keep}
    found = entries(root)
    total = sum(e.bytes for e in found)
    for entry in reversed(found):  # least recently used first
        if total <= limit:
            break
        if entry.folder.resolve() in kept:
            continue
        _remove(entry.folder)
        total -= entry.bytes
        removed.append(entry)
    return removed


def clear(older_than_days: float | None = None, root: Path | None = None) -> list[CacheEntry]:
    """Remove every atlas of the cache, or those not used for ``older_than_days``, and the
    combined-volume grids of renders (``combined/``) as old; returns the atlases removed."""
    if older_than_days is not None and not (
        math.isfinite(older_than_days) and older_than_days >= 0
    ):
        raise ArgumentError(f"--older-than {older_than_days:g}: give a number of days >= 0")
    removed = _remove_leftovers(root)
    cutoff = None if older_than_days is None else time.time() - older_than_days * DAY_S
    for entry in entries(root):
        if cutoff is None or entry.last_used < cutoff:
            _remove(entry.folder)
            removed.append(entry)
    base = cache_root() if root is None else Path(root)
    _remove_idle_locks(base)
    combined = base / COMBINED_DIR
    for grids in combined.glob("*.vdb") if combined.is_dir() else ():
        with contextlib.suppress(OSError):
            if cutoff is None or grids.stat().st_mtime < cutoff:
                grids.unlink()
    return removed


def _entry(folder: Path) -> CacheEntry:
    try:
        source = json.loads((folder / MANIFEST_NAME).read_text(encoding="utf-8"))["source"]["path"]
    except (OSError, ValueError, KeyError, TypeError):
        source = ""
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())
    return CacheEntry(folder, str(source), size, folder.stat().st_mtime)


def _remove_leftovers(root: Path | None) -> list[CacheEntry]:
    """Remove temporary folders of conversions interrupted more than a day ago."""
    root = cache_root() if root is None else Path(root)
    if not root.is_dir():
        return []
    removed = []
    old = time.time() - LEFTOVER_AGE_S
    for p in root.glob(".*"):
        leftover = ".partial-" in p.name or ".old-" in p.name
        if leftover and p.is_dir() and not p.is_symlink() and p.stat().st_mtime < old:
            removed.append(_entry(p))
            _remove(p)
    return removed


def _remove_idle_locks(root: Path) -> None:
    """Remove the conversion locks (:func:`conversion_lock`) of folders no longer in the
    cache that no process holds."""
    for lock in root.glob(".*.lock") if root.is_dir() else ():
        if (root / lock.name[1 : -len(".lock")]).exists():
            continue
        with contextlib.suppress(OSError), open(lock, "a", encoding="utf-8") as fh:
            if fcntl is not None:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # held: OSError, left alone
            lock.unlink()


def _remove(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)

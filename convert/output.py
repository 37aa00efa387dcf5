"""Atomic output folders: build in a temporary sibling, rename into place only on success."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError


def check_output(out: Path, force: bool, what: str = "output folder") -> None:
    """Refuse an output path that exists and is not an empty folder (unless forced)."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} exists and is not a folder: {out}")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputError(f"{what} is not empty: {out} (use --force to replace it)")


@contextmanager
def atomic_folder(out: Path, force: bool = False, what: str = "output folder") -> Iterator[Path]:
    """Yield a temporary sibling of ``out`` to fill; on success it replaces ``out``.

    On any exception (also GeneratorExit when a generator using it is closed) the temporary
    folder is removed and ``out`` is left exactly as it was.
    """
    out = Path(out)
    check_output(out, force, what)
    tmp = _make_temp_sibling(out)
    try:
        yield tmp
        _move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _make_temp_sibling(out: Path) -> Path:
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    except OSError as exc:
        blocker = next((p for p in (parent, *parent.parents) if p.exists()), None)
        why = exc.strerror
        if blocker is not None and not blocker.is_dir():
            why = f"{blocker} is a file, not a folder"
        raise OutputError(f"cannot create the output folder {out}: {why}") from None
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
    return tmp


def _move_into_place(tmp: Path, out: Path) -> None:
    old = None
    if out.is_dir():
        if any(out.iterdir()):
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
        else:
            out.rmdir()
    try:
        tmp.rename(out)
    except OSError:
        if old is not None:
            old.rename(out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)

"""Atomic output folders and files: build a temporary sibling, rename it into place on success."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import ArgumentError, OutputError


def check_output(out: Path, force: bool, what: str = "output folder") -> None:
    """Refuse an output path that exists and is not an empty folder (unless forced)."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} exists and is not a folder: {out}")
    check_not_empty(out, force, what)


def check_not_empty(
    out: Path, force: bool, what: str = "output folder", hint: str = "use --force to replace it"
) -> None:
    """Refuse a folder that holds anything, unless ``force``; ``hint`` says how to force it
    (the add-on's export names its Overwrite option)."""
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputError(f"{what} is not empty: {out} ({hint})")


def check_output_keeps_inputs(out: Path, source: Path, colors: Path | None) -> None:
    """Refuse an output folder that is or holds the label field or the colour table: replacing
    it (``--force``) would delete them."""
    target = out.resolve()
    for what, path in (("label field", source), ("colour table", colors)):
        if path is not None and Path(path).resolve().is_relative_to(target):
            raise ArgumentError(
                f"-o {out}: the output folder holds the {what} {path}, which replacing it would "
                "delete; choose another output folder"
            )


def check_output_folder(out: Path, force: bool, source: Path, colors: Path | None) -> None:
    """The guard of an output folder made from a label field (``convert``, ``mesh``), before
    the long read: refuse one that is or holds the label field or the colour table (exit 2),
    then one that exists and is not an empty folder, unless ``force`` (exit 1)."""
    check_output_keeps_inputs(out, source, colors)
    check_output(out, force)


def check_not_onto_itself(out: Path, folder: Path) -> None:
    """Refuse exporting the atlas in ``folder`` to ``out`` when both are the same folder."""
    if Path(out).absolute().resolve() == Path(folder).resolve():
        raise OutputError(f"cannot export the atlas onto itself: {out}")


def check_output_file(out: Path, force: bool) -> None:
    """Refuse an output file that exists (unless forced) or whose folder does not."""
    if out.exists() and not force:
        raise OutputError(f"{out} exists (use --force to replace it)")
    if not out.parent.is_dir():
        raise ArgumentError(f"-o {out}: the folder {out.parent} does not exist")


@contextmanager
def atomic_file(out: Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling path of the file ``out`` to write; on success it replaces
    ``out`` (an ordinary file, the umask's mode). On any exception it is removed and ``out``
    is left as it was. An existing ``out`` is refused unless ``force``."""
    out = Path(out)
    check_output_file(out, force)
    fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)  # mkstemp makes it private
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)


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

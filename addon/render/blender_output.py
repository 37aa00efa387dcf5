"""What Blender itself prints (render log lines, ``Saved: ...``, library warnings), hidden at
the level of the process's file descriptors while Python's own streams keep writing.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from typing import Any, TextIO

__all__ = ["hidden_output"]


@contextlib.contextmanager
def hidden_output(hide: bool = True) -> Iterator[None]:
    """Within the block, what Blender itself prints (render log lines, ``Saved: ...``, library
    warnings) goes nowhere, at the level of the process's file descriptors 1 and 2; Python's
    ``sys.stdout`` and ``sys.stderr`` keep writing where they wrote before."""
    if not hide:
        yield
        return
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    swapped: dict[str, TextIO] = {}
    try:
        for fd, name in ((1, "stdout"), (2, "stderr")):
            stream = getattr(sys, name)
            if _writes_to(stream, fd):
                swapped[name] = stream
                setattr(sys, name, _reopen(stream, saved[fd]))
        with tempfile.TemporaryFile() as sink:
            _flush_c_streams()
            for fd in saved:
                os.dup2(sink.fileno(), fd)
            try:
                yield
            finally:
                _flush_c_streams()
                for fd, copy in saved.items():
                    os.dup2(copy, fd)
    finally:
        for name, stream in swapped.items():
            getattr(sys, name).close()
            setattr(sys, name, stream)
        for copy in saved.values():
            os.close(copy)


def _writes_to(stream: Any, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError):
        return False


def _reopen(stream: TextIO, fd: int) -> TextIO:
    """A line-buffered text stream like ``stream`` on a copy of ``fd``."""
    encoding = getattr(stream, "encoding", None) or "utf-8"
    return open(os.dup(fd), "w", encoding=encoding, errors="backslashreplace", buffering=1)


def _flush_c_streams() -> None:
    """Flush C's stdio buffers (Blender prints through them) before file descriptors move."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        import ctypes

        ctypes.CDLL(None).fflush(None)

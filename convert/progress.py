"""Progress reporting: a bar on a terminal, silence elsewhere; lines said along the way."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Protocol, TextIO

#: Receives the lines long work says (``converting ... into the cache``), one call a line.
Say = Callable[[str], None]


def say_nothing(line: str) -> None:
    """A Say that shows nothing."""


class Progress(Protocol):
    """Receives (done, total, what) as long work advances."""

    def __call__(self, done: int, total: int, what: str) -> None: ...


def no_progress(done: int, total: int, what: str) -> None:
    """Progress that shows nothing."""


class TerminalBar:
    """A one-line progress bar on a terminal stream, redrawn at most 10 times a second."""

    def __init__(self, label: str, stream: TextIO | None = None, width: int = 30) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self._last = 0.0

    def __call__(self, done: int, total: int, what: str) -> None:
        now = time.monotonic()
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        filled = self.width * done // max(total, 1)
        bar = "#" * filled + "-" * (self.width - filled)
        line = f"\r{self.label} [{bar}] {done}/{total} {what[:40]:<40}"
        self.stream.write(line)
        if done >= total:
            self.stream.write("\r" + " " * len(line) + "\r")
        self.stream.flush()


def terminal_progress(label: str, stream: TextIO | None = None) -> Progress:
    """A TerminalBar where the stream is a terminal, else a silent progress."""
    stream = stream or sys.stderr
    return TerminalBar(label, stream) if stream.isatty() else no_progress

"""Ctrl-C and SIGTERM stop a command-line render at once, leaving nothing half-written.

Why not a Python signal handler alone: CPython runs handlers in the main thread between
bytecodes, and during a render the main thread is inside Cycles (``bpy.ops.render.render``)
until the image is done; handlers that Blender calls meanwhile run on its render threads,
and what they raise Blender swallows. So a cancelled render used to run to its end, write
its image and exit 0. Here the C-level part of Python's signal handling, which runs at once
in whatever thread the signal lands, writes the signal's number to a socket
(:func:`signal.set_wakeup_fd`); a watcher thread waiting on it (Cycles releases the GIL while
it renders) removes the partial files of the image in flight (its hidden temporary and its
sidecar's), prints one line and ends the process with ``os._exit``: 130 for Ctrl-C, 143 for
SIGTERM, within a moment whatever Cycles is doing. Finished images and their sidecars stay,
so a rerun resumes at the frames not finished. A ``--workers`` parent passes the signal on
to its worker processes (which stop the same way) and waits for them first.

Only the command line's processes use it (:func:`stop_on_signals` around their frame loop):
in a Python session of one's own (``api.render``, a notebook) Ctrl-C must not end the process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..plan.frames import Frame, sidecar_path

__all__ = ["EXIT_CODES", "InFlight", "partial_files", "stop_on_signals"]

#: The exit code each signal ends the process with (the shells' 128 + N).
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
_NAMES = {signal.SIGINT: "interrupted (Ctrl-C)", signal.SIGTERM: "terminated (SIGTERM)"}


def partial_files(image: Path) -> list[Path]:
    """The hidden temporaries a render of ``image`` may leave while in flight: the image's own
    (:func:`.still.render_still`'s ``.NAME.*.partial.EXT``) and its sidecar's."""
    image = Path(image)
    found = list(image.parent.glob(f".{image.stem}.*.partial{image.suffix}"))
    sidecar = sidecar_path(image)
    return [*found, sidecar.with_name(f".{sidecar.name}.partial")]


class InFlight:
    """An ``OnFrame`` (frame, what, ...) that remembers the image being rendered and how many
    are finished, and passes every call on to ``forward``."""

    def __init__(self, forward: Any = None) -> None:
        self.forward = forward
        self.current: Path | None = None
        self.finished = 0

    def __call__(self, frame: Frame, what: str, *rest: Any) -> None:
        if what == "start":
            self.current = frame.path
        elif what == "done":
            self.current, self.finished = None, self.finished + 1
        if self.forward is not None:
            self.forward(frame, what, *rest)

    def line(self, signum: int) -> str:
        """The one line a stop prints."""
        name = _NAMES.get(signum, f"signal {signum}")
        where = f" while rendering {self.current}, which was not written" if self.current else ""
        done = f"{self.finished} image{'s' if self.finished != 1 else ''} finished"
        return f"label-volumes: {name}{where}; {done}: run the same command again to go on"


def _stop(flight: InFlight, signum: int, on_stop: Callable[[int], None] | None) -> None:
    """Stop what ``on_stop`` stops (worker processes), remove the image in flight's partial
    files, say so in one line, end the process."""
    try:
        if on_stop is not None:
            on_stop(signum)
        if flight.current is not None:
            for path in partial_files(flight.current):
                with contextlib.suppress(OSError):
                    path.unlink()
        sys.stderr.write("\n" + flight.line(signum) + "\n")  # after a progress bar's line
        sys.stderr.flush()
    finally:
        os._exit(EXIT_CODES.get(signum, 1))


@contextlib.contextmanager
def stop_on_signals(
    flight: InFlight, on_stop: Callable[[int], None] | None = None
) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM end the process at once (see the module
    docstring), ``flight`` telling which image is in flight; ``on_stop(signum)`` first (the
    ``--workers`` parent passes the signal on to its workers and waits for them). Off the main
    thread: nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    previous = {s: signal.signal(s, lambda *_: None) for s in EXIT_CODES}
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    leaving = threading.Event()

    def watch() -> None:
        while True:
            data = reader.recv(1)
            if not data or leaving.is_set():
                return
            if data[0] in EXIT_CODES:
                _stop(flight, data[0], on_stop)

    watcher = threading.Thread(target=watch, name="label-volumes-stop", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        leaving.set()
        signal.set_wakeup_fd(old_fd)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        writer.close()  # the watcher's recv returns b"": it ends
        watcher.join(timeout=1.0)
        reader.close()

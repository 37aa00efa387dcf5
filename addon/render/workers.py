"""Worker processes: ``python -m <package>.addon.render.workers FRAMES.pickle`` renders the
pickled :class:`WorkerTask` (frames and how loudly) with its own bpy (never in a thread: Blender
must run in a process's main thread) and reports each frame as a JSON line on its stdout.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from ...convert.errors import FarmError, LabelVolumesError
from ..plan.frames import Frame

#: Told of a frame's events with where it rendered: (frame, "done", " (worker 2)").
OnFrameAt = Callable[[Frame, str, str], None]
#: Told of a frame whose job failed in a worker that went on with the other jobs, and why.
OnFailed = Callable[[Frame, str], None]

__all__ = [
    "OnFailed",
    "OnFrameAt",
    "WorkerTask",
    "chunks",
    "run_worker",
    "run_workers",
    "stop_workers",
    "worker_command",
]

#: The worker processes running now (to pass a stop on to: :func:`stop_workers`).
_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()
#: How long a stopped worker may take to clean up and exit (s).
STOP_WAIT_S = 1.5


@dataclass(frozen=True)
class WorkerTask:
    """What one worker process renders: its frames, whether Blender's own output shows, and
    whether a job that fails is reported and the others rendered (``keep_going``) or the
    worker stops at it."""

    frames: tuple[Frame, ...]
    verbose: bool = False
    keep_going: bool = False


def worker_command(task_file: Path) -> list[str]:
    """The command of a worker process rendering the :class:`WorkerTask` pickled in
    ``task_file``."""
    return [sys.executable, "-m", __name__, str(task_file)]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the worker is killed when the process (thread) that started it dies."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


@contextlib.contextmanager
def _task_file(task: WorkerTask) -> Iterator[Path]:
    fd, name = tempfile.mkstemp(prefix="label-volumes-frames.", suffix=".pickle")
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(task, fh)
    try:
        yield Path(name)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(name)


def run_worker(
    frames: Sequence[Frame],
    on: Callable[[Frame, str], None],
    verbose: bool = False,
    on_failed: OnFailed | None = None,
) -> None:
    """Render ``frames`` in a new worker process, passing its frame events to ``on`` as they
    come; raises FarmError where it fails. With ``on_failed``, a job that fails is told to it
    and the worker goes on with the other jobs' frames. Its stderr goes to a temporary file (a
    pipe nobody reads while the events are followed could fill up and stall it)."""
    by_index = {f.index: f for f in frames}
    error, code, reported = "", 1, False
    task = WorkerTask(tuple(frames), verbose, keep_going=on_failed is not None)
    with (
        _task_file(task) as file,
        tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace") as stderr,
        subprocess.Popen(
            worker_command(file), stdout=subprocess.PIPE, stderr=stderr,
            text=True, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        ) as proc,
    ):  # fmt: skip
        assert proc.stdout is not None
        with _RUNNING_LOCK:
            _RUNNING.add(proc)
        for line in proc.stdout:
            try:
                event = json.loads(line)
            except ValueError:  # Blender's own output (--verbose): passed on
                sys.stderr.write(line)
                continue
            if not isinstance(event, dict):
                continue
            if "error" in event:
                error, code, reported = str(event["error"]), int(event.get("code", 1)), True
            elif "failed" in event and on_failed is not None and event["failed"] in by_index:
                on_failed(by_index[event["failed"]], str(event.get("why", "")))
            elif event.get("index") in by_index:
                on(by_index[event["index"]], event["what"])
        proc.wait()
        with _RUNNING_LOCK:
            _RUNNING.discard(proc)
        stderr.seek(0)
        if proc.returncode != 0 and not error:
            tail = stderr.read().strip().splitlines()[-3:]
            error = f"worker exited with code {proc.returncode}: " + " | ".join(tail)
    if error:
        raise FarmError(error, code, reported)


def stop_workers(signum: int) -> None:
    """Send ``signum`` to every running worker (each stops at once and removes its image in
    flight) and wait for them a moment; those still running then are killed."""
    with _RUNNING_LOCK:
        procs = list(_RUNNING)
    for proc in procs:
        with contextlib.suppress(OSError):
            proc.send_signal(signum)
    for proc in procs:
        try:
            proc.wait(timeout=STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            proc.kill()


def chunks(frames: Sequence[Frame], size: int) -> list[list[Frame]]:
    """``frames`` in runs of ``size`` (the last one shorter)."""
    size = max(1, size)
    return [list(frames[n : n + size]) for n in range(0, len(frames), size)]


def run_workers(
    chunks: Sequence[Sequence[Frame]],
    verbose: bool,
    progress: OnFrameAt,
    on_failed: OnFailed | None = None,
) -> None:
    """Each chunk in its own worker process, all at once; combined progress. With
    ``on_failed``, a job that fails is told to it and every worker goes on with the other
    jobs; without, the first failure stops the other workers too (SIGTERM: each removes its
    image in flight) and is raised."""
    errors: list[FarmError] = []

    def work(n: int, chunk: Sequence[Frame]) -> None:
        def on(f: Frame, what: str) -> None:
            if what != "start":
                progress(f, what, f" (worker {n})")

        try:
            run_worker(chunk, on, verbose, on_failed)
        except FarmError as exc:
            with _RUNNING_LOCK:
                first = not errors
                errors.append(FarmError(f"worker {n}: {exc}", exc.exit_code))
            if first:  # the others' work is lost anyway: no need to wait for it
                stop_workers(signal.SIGTERM)

    threads = [threading.Thread(target=work, args=(n, c)) for n, c in enumerate(chunks, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]


def _worker_main(argv: Sequence[str]) -> int:
    """``python -m ...addon.render.workers TASK.pickle``: render, one JSON line a frame."""
    from .blender_output import hidden_output
    from .cancel import InFlight, stop_on_signals
    from .frame_loop import render_frames

    with open(argv[0], "rb") as fh:
        task: WorkerTask = pickle.load(fh)

    def tell(event: dict) -> None:  # sys.stdout: the pipe, also inside hidden_output
        sys.stdout.write(json.dumps(event) + "\n")
        sys.stdout.flush()

    def on(frame: Frame, what: str) -> None:
        tell({"index": frame.index, "what": what})

    def failed(frame: Frame, exc: LabelVolumesError) -> None:
        tell({"failed": frame.index, "why": str(exc), "code": exc.exit_code})

    flight = InFlight(on)
    on_failure = failed if task.keep_going else None
    try:
        with hidden_output(hide=not task.verbose), stop_on_signals(flight):
            render_frames(task.frames, on_frame=flight, on_failure=on_failure)
    except LabelVolumesError as exc:
        sys.stdout.write(json.dumps({"error": str(exc), "code": exc.exit_code}) + "\n")
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))

"""Running a batch's frames: in this process, in ``--workers N`` processes, or as Dask tasks.

Every way ends the same: images (with their sidecars, see :mod:`.frames`) in the output
folders, frames already rendered with the same settings skipped, the movies assembled once all
their frames exist (:mod:`.movie`), and one summary line. A worker process, local or started by
a Dask task, is ``python -m <package>.addon.farm FRAMES.pickle``: it renders the pickled
:class:`.frames.Frame` list with its own bpy (never in a thread of a Dask worker: Blender must
run in a process's main thread) and reports each frame as a JSON line on its stdout. A Dask
task that fails, or whose worker is lost, is retried by Dask.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError, FarmError, LabelVolumesError
from ..plan.frames import Frame, batch_frames, is_done, select_frames, sidecar_path
from ..plan.jobs import RenderJob
from .movie import check_movies, movies_of, ready, write_movie

__all__ = ["BatchOptions", "FarmError", "render_task", "run_batch", "run_worker", "worker_command"]

Say = Callable[[str], None]
#: Attempts of a Dask task beyond the first (a failed task or a lost worker).
TASK_RETRIES = 3


@dataclass
class BatchOptions:
    """How to run a batch: which frames, where, and how loudly."""

    frames: tuple[int, int] | None = None
    shard: tuple[int, int] | None = None
    workers: int = 1
    dask: str | None = None
    task_frames: int | None = None
    verbose: bool = False
    rerender: bool = False  # render animation frames even where already rendered


def run_batch(jobs: Sequence[RenderJob], options: BatchOptions, say: Say) -> str:
    """Render the selected frames of ``jobs`` and the movies they complete; returns the
    summary line (``rendered 6 images in 4.2 s: ...``)."""
    start = time.perf_counter()
    everything = batch_frames(jobs)
    movies = movies_of(jobs, everything)
    check_movies(jobs, movies)
    if options.workers < 1:
        raise ArgumentError(f"--workers must be at least 1, got {options.workers}")
    if options.task_frames is not None and options.task_frames < 1:
        raise ArgumentError(f"--task-frames must be at least 1, got {options.task_frames}")
    if options.dask is not None and options.workers > 1:
        raise ArgumentError("--workers and --dask exclude each other (Dask has its own workers)")
    numbers = select_frames(len(everything), options.frames, options.shard)
    selected = [everything[n] for n in numbers]
    progress = _Progress(len(selected), say)
    if options.rerender:  # forget what was rendered: sidecars go, images are replaced
        chosen = set(numbers)
        stale = [m.path for m in movies if any(f.index in chosen for f in m.frames)]
        for path in [f.path for f in selected] + stale:
            with contextlib.suppress(OSError):
                sidecar_path(path).unlink()
    todo = []
    for f in selected:
        if is_done(f):
            progress(f, "skipped")
        else:
            todo.append(f)
    if todo and (options.dask is not None or options.workers > 1):
        _convert_sources(todo, say)
        if options.dask is not None:
            _run_dask(todo, options, progress)
        else:
            chunks = _chunks(todo, math.ceil(len(todo) / options.workers))
            _run_workers(chunks, options.verbose, progress)
    elif todo:
        from .cli import hidden_output
        from .frame_loop import render_frames

        with hidden_output(hide=not options.verbose):
            render_frames(todo, report=say, on_frame=progress, skip_done=False)
    made = [m for m in movies if m.ready() and not m.is_current()]
    for movie in made:
        say(f"assembling {movie.path} ({len(movie.frames)} frames, {float(movie.rate):g} fps)")
        write_movie(movie)
    for movie in (m for m in movies if not m.ready()):
        missing = sum(not ready(f) for f in movie.frames)
        say(f"movie {movie.path}: not assembled yet, {missing} of its frames still to render")
    return progress.summary(time.perf_counter() - start, [m.path for m in made])


class _Progress:
    """Combined progress of every process: ``[k/T] rendering ...`` lines, and the tally."""

    def __init__(self, total: int, say: Say) -> None:
        self.total, self.say = total, say
        self.rendered: list[Path] = []
        self.skipped = 0
        self.lock = threading.Lock()

    def __call__(self, frame: Frame, what: str, where: str = "") -> None:
        with self.lock:
            done = len(self.rendered) + self.skipped
            w, h = frame.job.size
            if what == "start":
                self.say(f"[{done + 1}/{self.total}] rendering {frame.path} ({w}x{h}, "
                         f"{frame.job.preset})")  # fmt: skip
            elif what == "done":
                self.rendered.append(frame.path)
                if where:
                    self.say(f"[{done + 1}/{self.total}] rendered {frame.path}{where}")
            elif what == "skipped":
                self.skipped += 1

    def summary(self, seconds: float, movies: Sequence[Path]) -> str:
        shown = ", ".join(str(p) for p in self.rendered[:3])
        shown += " ..." if len(self.rendered) > 3 else ""
        n = len(self.rendered)
        line = f"rendered {'1 image' if n == 1 else f'{n} images'} in {seconds:.1f} s"
        if self.skipped:
            line += f" ({self.skipped} already rendered)"
        line += f": {shown}" if shown else ""
        for movie in movies:
            line += f"; movie {movie}"
        return line


def _chunks(frames: Sequence[Frame], size: int) -> list[list[Frame]]:
    size = max(1, size)
    return [list(frames[n : n + size]) for n in range(0, len(frames), size)]


def _convert_sources(frames: Sequence[Frame], say: Say) -> None:
    """Convert each label field once, here, before processes that would race for the cache."""
    from ...convert.cache import cache_folder, cached_conversion
    from ...convert.manifest import is_atlas_folder
    from ...convert.progress import terminal_progress

    seen = set()
    for f in frames:
        key = (f.job.source, f.job.colors)
        if f.job.source.is_dir() or key in seen:
            continue
        seen.add(key)
        folder = cache_folder(f.job.source, f.job.colors)
        if not is_atlas_folder(folder):
            say(f"converting {f.job.source.name} into the cache {folder} (once per file)")
            cached_conversion(f.job.source, f.job.colors, progress=terminal_progress("converting"))


# ---------------------------------------------------------------------------- worker processes


def worker_command(frames_file: Path, verbose: bool = False) -> list[str]:
    """The command of a worker process rendering the frames pickled in ``frames_file``."""
    return [sys.executable, "-m", __name__, str(frames_file), *(["--verbose"] if verbose else [])]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the worker is killed when the process (thread) that started it dies."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


@contextlib.contextmanager
def _frames_file(frames: Sequence[Frame]) -> Iterator[Path]:
    fd, name = tempfile.mkstemp(prefix="label-volumes-frames.", suffix=".pickle")
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(list(frames), fh)
    try:
        yield Path(name)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(name)


def run_worker(
    frames: Sequence[Frame],
    on: Callable[[Frame, str], None],
    verbose: bool = False,
) -> None:
    """Render ``frames`` in a new worker process, passing its frame events to ``on`` as they
    come; raises FarmError where it fails. Its stderr goes to a temporary file (a pipe nobody
    reads while the events are followed could fill up and stall it)."""
    by_index = {f.index: f for f in frames}
    error, code, reported = "", 1, False
    with (
        _frames_file(frames) as file,
        tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace") as stderr,
        subprocess.Popen(
            worker_command(file, verbose), stdout=subprocess.PIPE, stderr=stderr,
            text=True, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        ) as proc,
    ):  # fmt: skip
        assert proc.stdout is not None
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
            elif event.get("index") in by_index:
                on(by_index[event["index"]], event["what"])
        proc.wait()
        stderr.seek(0)
        if proc.returncode != 0 and not error:
            tail = stderr.read().strip().splitlines()[-3:]
            error = f"worker exited with code {proc.returncode}: " + " | ".join(tail)
    if error:
        raise FarmError(error, code, reported)


def _run_workers(chunks: Sequence[Sequence[Frame]], verbose: bool, progress: _Progress) -> None:
    """Each chunk in its own worker process, all at once; combined progress."""
    errors: list[FarmError] = []

    def work(n: int, chunk: Sequence[Frame]) -> None:
        def on(f: Frame, what: str) -> None:
            if what != "start":
                progress(f, what, f" (worker {n})")

        try:
            run_worker(chunk, on, verbose)
        except FarmError as exc:
            errors.append(FarmError(f"worker {n}: {exc}", exc.exit_code))

    threads = [threading.Thread(target=work, args=(n, c)) for n, c in enumerate(chunks, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]


# ---------------------------------------------------------------------------- Dask


def render_task(
    frames: Sequence[Frame], verbose: bool = False
) -> tuple[list[tuple[int, str]], FarmError | None]:
    """A Dask task: render ``frames`` in a new worker process; returns (index, done|skipped)
    per frame, and the error the worker reported (a bad input, the same on every try), if any.
    Raises FarmError, so that Dask retries the task, where the process crashed."""
    events: list[tuple[int, str]] = []
    try:
        run_worker(frames, lambda f, what: events.append((f.index, what)), verbose)
    except FarmError as exc:
        if not exc.reported:
            raise
        return [], exc
    return [(i, w) for i, w in events if w != "start"], None


@contextlib.contextmanager
def dask_client(address: str) -> Iterator[Any]:
    """A client of the cluster at ``address``, or of a new local cluster for ``local:N``
    (N worker processes, one thread each)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ArgumentError(
            "--dask needs the distributed package: pip install distributed"
        ) from None
    if address.startswith("local:"):
        count = address.split(":", 1)[1]
        if not count.isdigit() or int(count) < 1:
            raise ArgumentError(f"--dask {address}: expected local:N with N >= 1 workers")
        import logging

        with (
            LocalCluster(
                n_workers=int(count),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                memory_limit=0,
                silence_logs=logging.ERROR,
            ) as cluster,  # fmt: skip
            Client(cluster) as client,
        ):
            yield client
        return
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ArgumentError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    with client:
        yield client


def _run_dask(frames: Sequence[Frame], options: BatchOptions, progress: _Progress) -> None:
    """The frames as Dask tasks of ``task_frames`` frames each (default: about two tasks per
    worker); progress as tasks complete."""
    from distributed import as_completed

    with dask_client(options.dask or "") as client:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = options.task_frames or math.ceil(len(frames) / (2 * workers))
        chunks = _chunks(frames, size)
        futures = client.map(
            render_task, chunks, verbose=options.verbose, retries=TASK_RETRIES, pure=False
        )
        by_index = {f.index: f for f in frames}
        for future in as_completed(futures):
            try:
                events, error = future.result()
            except Exception as exc:  # crashed or lost on every try, or Dask's own trouble
                raise FarmError(f"a Dask task failed {TASK_RETRIES + 1} times: {exc}") from None
            if error is not None:
                raise FarmError(f"a Dask task: {error}", error.exit_code)
            for index, _ in events:  # "skipped": done by a lost attempt
                progress(by_index[index], "done", " (dask)")


# ---------------------------------------------------------------------------- worker main


def _worker_main(argv: Sequence[str]) -> int:
    """``python -m ...addon.farm FRAMES.pickle [--verbose]``: render, one JSON line a frame."""
    from .cli import hidden_output
    from .frame_loop import render_frames

    with open(argv[0], "rb") as fh:
        frames: list[Frame] = pickle.load(fh)

    def on(frame: Frame, what: str) -> None:  # sys.stdout: the pipe, also inside hidden_output
        sys.stdout.write(json.dumps({"index": frame.index, "what": what}) + "\n")
        sys.stdout.flush()

    try:
        with hidden_output(hide="--verbose" not in argv):
            render_frames(frames, on_frame=on)
    except LabelVolumesError as exc:
        sys.stdout.write(json.dumps({"error": str(exc), "code": exc.exit_code}) + "\n")
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))

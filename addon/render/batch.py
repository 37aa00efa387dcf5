"""Running a batch's frames: in this process, in ``--workers N`` processes, or as Dask tasks.

Every way ends the same: images (with their sidecars, see :mod:`..plan.frames`) in the output
folders, frames already rendered with the same settings skipped, the movies assembled once all
their frames exist (:mod:`.movie`), and one summary line. Worker processes are
:mod:`.workers`, Dask tasks :mod:`.dask_farm`.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from ...convert.cache import convert_into_cache
from ...convert.errors import ArgumentError, LabelVolumesError
from ...convert.progress import Say
from ..plan.checks import selector_problems
from ..plan.frames import Frame, batch_frames, is_done, select_frames, sidecar_path
from ..plan.jobs import RenderJob
from .blender_output import hidden_output
from .cancel import InFlight, stop_on_signals
from .movie import check_movies, movies_of, ready, write_movie

__all__ = ["BatchOptions", "BatchResult", "Progress", "run_batch"]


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
    #: Stills too are skipped where already rendered with the same settings (a TOML batch's).
    resume_stills: bool = False
    #: Stop at the first job that fails (raising its error) instead of going on with the rest.
    fail_fast: bool = False

    def check(self) -> None:
        """Refuse (ArgumentError, one line) options that contradict each other, before any
        frame is planned."""
        if self.workers < 1:
            raise ArgumentError(f"--workers must be at least 1, got {self.workers}")
        if self.task_frames is not None and self.task_frames < 1:
            raise ArgumentError(f"--task-frames must be at least 1, got {self.task_frames}")
        if self.dask is not None and self.workers > 1:
            raise ArgumentError(
                "--workers and --dask exclude each other (Dask has its own workers)"
            )


@dataclass(frozen=True)
class BatchResult:
    """What a batch did: its summary line and one line per job that failed (empty: none)."""

    summary: str
    failures: tuple[str, ...] = ()


def run_batch(jobs: Sequence[RenderJob], options: BatchOptions, say: Say) -> BatchResult:
    """Render the selected frames of ``jobs`` and the movies they complete; returns the
    summary line (``rendered 6 images in 4.2 s: ...``) and a line for each job that failed
    while the others went on, in this process, in worker processes or on Dask
    (``options.fail_fast``, or a batch of one job: the first failure raises instead)."""
    options.check()
    _check_selectors(jobs)
    start = time.perf_counter()
    everything = batch_frames(jobs)
    if options.resume_stills:
        everything = [f if f.animated else replace(f, resumable=True) for f in everything]
    movies = movies_of(jobs, everything)
    check_movies(jobs, movies)
    numbers = select_frames(len(everything), options.frames, options.shard)
    selected = [everything[n] for n in numbers]
    progress = Progress(len(selected), say)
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
    alone = len(jobs) == 1  # nothing to go on with: its error is the one line
    keep_going = not (options.fail_fast or alone)
    flight = InFlight(progress)
    on_failed = progress.failed if keep_going else None
    if todo and (options.dask is not None or options.workers > 1):
        todo = _convert_sources(todo, say, on_failed)
        if options.dask is not None:
            from .dask_farm import run_dask, stop_dask  # distributed is optional

            with stop_on_signals(flight, on_stop=stop_dask):
                run_dask(todo, options.dask, options.task_frames, options.verbose, flight,
                         on_failed)  # fmt: skip
        else:
            from .workers import chunks, run_workers, stop_workers

            with stop_on_signals(flight, on_stop=stop_workers):
                run_workers(chunks(todo, math.ceil(len(todo) / options.workers)),
                            options.verbose, flight, on_failed)  # fmt: skip
    elif todo:
        from .frame_loop import render_frames  # bpy: imported where this process renders

        with hidden_output(hide=not options.verbose), stop_on_signals(flight):
            render_frames(todo, say=say, on_frame=flight, skip_done=False, on_failure=on_failed)
    made = [m for m in movies if m.ready() and not m.is_current()]
    for movie in made:
        say(f"assembling {movie.path} ({len(movie.frames)} frames, {float(movie.rate):g} fps)")
        write_movie(movie)
    for movie in (m for m in movies if not m.ready()):
        missing = sum(not ready(f) for f in movie.frames)
        say(f"movie {movie.path}: not assembled yet, {missing} of its frames still to render")
    summary = progress.summary(time.perf_counter() - start, [m.path for m in made])
    return BatchResult(summary, progress.failures())


class Progress:
    """Combined progress of every process: ``[k/T] rendering ...`` lines as frames start and
    finish (in the order they do), and the tally, whose summary lists frames in frame order."""

    def __init__(self, total: int, say: Say) -> None:
        self.total, self.say = total, say
        #: The frames rendered, as (frame number in the batch, image), in completion order.
        self.rendered: list[tuple[int, Path]] = []
        self.skipped = 0
        #: One line per job that failed (job index: its line), and the frames of those jobs
        #: left unrendered.
        self.failed_jobs: dict[int, str] = {}
        self.not_rendered = 0
        self.lock = threading.Lock()

    def __call__(self, frame: Frame, what: str, where: str = "") -> None:
        with self.lock:
            done = len(self.rendered) + self.skipped + self.not_rendered
            w, h = frame.job.size
            if what == "start":
                self.say(f"[{done + 1}/{self.total}] rendering {frame.path} ({w}x{h}, "
                         f"{frame.job.preset})")  # fmt: skip
            elif what == "done":
                self.rendered.append((frame.index, frame.path))
                if where:
                    self.say(f"[{done + 1}/{self.total}] rendered {frame.path}{where}")
            elif what == "skipped":
                self.skipped += 1

    def failed(self, frame: Frame, why: object) -> None:
        """Note that ``frame``'s job failed (its other frames are not rendered), and why; a
        job is listed once, though several worker processes may each have had its frames."""
        job = frame.job
        with self.lock:
            self.not_rendered += 1  # its other frames are not counted: never started
            if frame.job_index in self.failed_jobs:
                return
            name = f"{job.source.name} -> {frame.path.name}"
            self.failed_jobs[frame.job_index] = f"job {frame.job_index + 1} ({name}) failed: {why}"
            self.say(f"error: job {frame.job_index + 1} ({name}): {why}; going on with the "
                     "others")  # fmt: skip

    def failures(self) -> tuple[str, ...]:
        """The failed jobs' lines, in job order."""
        return tuple(line for _, line in sorted(self.failed_jobs.items()))

    def summary(self, seconds: float, movies: Sequence[Path]) -> str:
        """The closing line: images rendered (the first three in frame order), skipped ones,
        seconds and the movies made."""
        in_order = [path for _, path in sorted(self.rendered, key=lambda r: r[0])]
        shown = ", ".join(str(p) for p in in_order[:3])
        shown += " ..." if len(self.rendered) > 3 else ""
        n = len(self.rendered)
        line = f"rendered {'1 image' if n == 1 else f'{n} images'} in {seconds:.1f} s"
        if self.skipped:
            line += f" ({self.skipped} already rendered)"
        line += f": {shown}" if shown else ""
        for movie in movies:
            line += f"; movie {movie}"
        return line


def _check_selectors(jobs: Sequence[RenderJob]) -> None:
    """Refuse, before the first render, every selector that matches nothing in its job's
    atlas (where the atlas is known): all of them at once, one line each."""
    problems = selector_problems(jobs)
    if len(problems) == 1:
        raise ArgumentError(problems[0])
    if problems:
        raise ArgumentError(f"{len(problems)} selectors match no structure:\n  "
                            + "\n  ".join(problems))  # fmt: skip


def _convert_sources(
    frames: Sequence[Frame], say: Say, on_failed: Callable[[Frame, object], None] | None
) -> list[Frame]:
    """Convert each label field once, here, before processes that would race for the cache;
    returns the frames left to render. A field that cannot be converted raises, or, with
    ``on_failed``, fails the jobs rendering it (told once each) and their frames are left out."""
    bad: dict[tuple, LabelVolumesError] = {}
    seen: set[tuple] = set()
    left, failed_jobs = [], set()
    for f in frames:
        key = (f.job.source, f.job.colors)
        if not f.job.source.is_dir() and key not in seen:
            seen.add(key)
            try:
                convert_into_cache(f.job.source, f.job.colors, say)
            except LabelVolumesError as exc:
                if on_failed is None:
                    raise
                bad[key] = exc
        if key not in bad:
            left.append(f)
        elif f.job_index not in failed_jobs:
            failed_jobs.add(f.job_index)
            on_failed(f, bad[key])  # type: ignore[misc]
    return left

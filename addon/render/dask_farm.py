"""Dask tasks: each renders a few frames in a new worker process (:mod:`.workers`); a task
that fails, or whose worker is lost, is retried by Dask.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from typing import Any

from ...convert.errors import ArgumentError, FarmError
from ..plan.frames import Frame
from .workers import OnFrameAt, chunks, run_worker

__all__ = ["TASK_RETRIES", "dask_client", "render_task", "run_dask"]

#: Attempts of a Dask task beyond the first (a failed task or a lost worker).
TASK_RETRIES = 3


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


def run_dask(
    frames: Sequence[Frame],
    address: str,
    task_frames: int | None,
    verbose: bool,
    progress: OnFrameAt,
) -> None:
    """The frames as Dask tasks of ``task_frames`` frames each (default: about two tasks per
    worker); progress as tasks complete."""
    from distributed import as_completed

    with dask_client(address) as client:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = task_frames or math.ceil(len(frames) / (2 * workers))
        futures = client.map(
            render_task, chunks(frames, size), verbose=verbose, retries=TASK_RETRIES, pure=False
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

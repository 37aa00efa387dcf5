"""Dask tasks: each renders a few frames in a new worker process (:mod:`.workers`); a task
that fails, or whose worker is lost, is retried by Dask.

A run ends in one line whatever the cluster does: a job that fails is told and the others
render (unless stopping at the first failure); a worker that dies on every try of a task, or a
scheduler that is lost, ends the run saying how many frames are finished and that the same
command renders the rest; Ctrl-C or SIGTERM (:func:`stop_dask`) stops the tasks' render
processes where they run (a Dask :class:`distributed.Event` that every task watches: each
render process then removes its image in flight) and cancels the tasks.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import sys
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError, FarmError
from ..plan.frames import Frame
from .workers import STOP_WAIT_S, OnFailed, OnFrameAt, chunks, run_worker, stop_workers

__all__ = ["TASK_RETRIES", "dask_client", "render_task", "run_dask", "stop_dask"]

#: Attempts of a Dask task beyond the first (a failed task or a lost worker).
TASK_RETRIES = 3
#: How often a task looks whether the run was stopped (s).
STOP_POLL_S = 0.2
#: What stops the run in progress (:func:`stop_dask`), where one is.
_STOPPERS: list[Callable[[], None]] = []


def render_task(
    frames: Sequence[Frame], verbose: bool = False, keep_going: bool = False, stop: str = ""
) -> tuple[list[tuple[int, str]], FarmError | None, list[tuple[int, str]]]:
    """A Dask task: render ``frames`` in a new worker process; returns (index, done|skipped)
    per frame, the error the worker reported (a bad input, the same on every try) if any, and
    (index, why) per job that failed while the worker went on (``keep_going``). Raises
    FarmError, so that Dask retries the task, where the process crashed. ``stop`` names the
    Dask Event that, once set, stops the render process at once."""
    events: list[tuple[int, str]] = []
    failures: list[tuple[int, str]] = []
    on_failed = (lambda f, why: failures.append((f.index, why))) if keep_going else None
    with _stopped_by(stop) as stopped:
        if stopped():  # a retry after the run was stopped: nothing to render
            return [], None, []
        try:
            run_worker(frames, lambda f, what: events.append((f.index, what)), verbose, on_failed)
        except FarmError as exc:
            if stopped():  # the run was stopped: not a failure, nothing to retry
                return [], None, []
            if not exc.reported:
                raise
            return [], exc, failures
    return [(i, w) for i, w in events if w != "start"], None, failures


@contextlib.contextmanager
def _stopped_by(name: str) -> Iterator[Callable[[], bool]]:
    """Within the block, a set Dask Event ``name`` stops this process's render processes
    (looked at every :data:`STOP_POLL_S`); yields a function telling whether it is set."""
    if not name:
        yield lambda: False
        return
    from distributed import Event

    event, over, seen = Event(name), threading.Event(), threading.Event()  # the task's client

    def is_set() -> bool:
        with contextlib.suppress(Exception):  # the scheduler gone: the task ends anyway
            if seen.is_set() or event.is_set():
                seen.set()
        return seen.is_set()

    def watch() -> None:
        while not over.wait(STOP_POLL_S):
            if is_set():  # again each time: a render process started since is stopped too
                stop_workers(signal.SIGTERM)

    watcher = threading.Thread(target=watch, name="label-volumes-dask-stop", daemon=True)
    watcher.start()
    try:
        yield is_set
    finally:
        over.set()
        watcher.join(timeout=STOP_POLL_S + STOP_WAIT_S + 1)


@contextlib.contextmanager
def dask_client(address: str) -> Iterator[Any]:
    """A client of the cluster at ``address``, or of a new local cluster for ``local:N``
    (N worker processes, one thread each). ``tls://`` addresses use Dask's own security
    configuration (``distributed.comm.tls.*``: certificates and keys)."""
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
        _quiet_resource_tracker()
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
    if address.startswith("tls://"):
        _check_tls(address)
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ArgumentError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    with client:
        yield client


def _check_tls(address: str) -> None:
    """Refuse (one line) a ``tls://`` address where Dask's configuration gives the client no
    certificate authority, certificate or key to connect with."""
    import dask.config
    from distributed.security import Security

    for key in ("ca-file", "client.cert", "client.key"):
        named = dask.config.get(f"distributed.comm.tls.{key}", None)
        if named and not Path(named).is_file():
            raise ArgumentError(f"--dask {address}: Dask's configuration names {named} as "
                                f"distributed.comm.tls.{key}: no such file")  # fmt: skip
    try:
        context = Security().get_connection_args("client").get("ssl_context")
    except (OSError, ValueError) as exc:  # a configured file missing or not a certificate
        raise ArgumentError(f"--dask {address}: Dask's TLS configuration: {exc}") from None
    if context is None:
        raise ArgumentError(
            f"--dask {address}: Dask's configuration has no TLS settings for a client "
            "(distributed.comm.tls.ca-file and client cert and key: see the README's "
            "'Splitting the work')"
        )


def _quiet_resource_tracker() -> None:
    """A run stopped by a signal ends with ``os._exit`` (:mod:`.cancel`), leaving the local
    cluster's semaphores to multiprocessing's resource tracker, a process of its own that
    cleans them up and would warn about them on our stderr after the one line. The tracker
    takes its warning filters from ``sys.warnoptions`` when it starts (with the cluster)."""
    quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
    if quiet not in sys.warnoptions:
        sys.warnoptions.append(quiet)


def stop_dask(signum: int) -> None:
    """Stop the Dask run in progress (Ctrl-C, SIGTERM): its tasks' render processes stop and
    remove their images in flight, its tasks are cancelled."""
    for stop in list(_STOPPERS):
        stop()


def run_dask(
    frames: Sequence[Frame],
    address: str,
    task_frames: int | None,
    verbose: bool,
    progress: OnFrameAt,
    on_failed: OnFailed | None = None,
) -> None:
    """The frames as Dask tasks of ``task_frames`` frames each (default: about two tasks per
    worker); progress as tasks complete. With ``on_failed``, a job that fails is told to it
    and the other jobs render; without, the first failure ends the run (FarmError)."""
    from distributed import Event, as_completed, wait

    with _quiet_dask(), dask_client(address) as client:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = task_frames or math.ceil(len(frames) / (2 * workers))
        name = f"label-volumes-stop-{uuid.uuid4().hex}"
        futures = client.map(render_task, chunks(frames, size), verbose=verbose,
                             keep_going=on_failed is not None, stop=name,
                             retries=TASK_RETRIES, pure=False)  # fmt: skip

        # a local cluster's worker processes share our stderr: once their tasks have stopped
        # they are ended at once, before they can log the scheduler going with this process
        local = list(client.run(os.getpid).values()) if address.startswith("local:") else []

        def stop() -> None:
            with contextlib.suppress(Exception):
                Event(name, client=client).set()
                wait(futures, timeout=STOP_WAIT_S + 2 * STOP_POLL_S)
            with contextlib.suppress(Exception):
                client.cancel(futures, force=True)
            for pid in local:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)

        by_index = {f.index: f for f in frames}
        finished = 0
        _STOPPERS.append(stop)
        try:
            for future in as_completed(futures):
                try:
                    events, error, failures = future.result()
                except Exception as exc:  # crashed or lost on every try, or the scheduler lost
                    raise FarmError(_ended(exc, address, finished, len(frames))) from None
                if error is not None:
                    raise FarmError(f"a Dask task: {error}", error.exit_code)
                for index, why in failures:
                    on_failed(by_index[index], why)  # type: ignore[misc]
                for index, _ in events:  # "skipped": done by a lost attempt
                    finished += 1
                    progress(by_index[index], "done", " (dask)")
        finally:
            _STOPPERS.remove(stop)


def _ended(exc: Exception, address: str, finished: int, total: int) -> str:
    """The one line of a run that Dask ended: why, the frames finished, how to go on."""
    if "scheduler-connection-lost" in str(exc) or type(exc).__name__ == "CommClosedError":
        why = f"lost the connection to the Dask scheduler at {address}"
    elif type(exc).__name__ == "KilledWorker":
        tries = getattr(exc, "allowed_failures", TASK_RETRIES) + 1
        why = f"a Dask task's worker died on each of its {tries} tries (KilledWorker)"
    else:
        why = f"a Dask task failed {TASK_RETRIES + 1} times: {exc}"
    frames = f"{finished} of {total} frame{'s' if total != 1 else ''}"
    return f"{why}; {frames} finished: run the same command again to render the rest"


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Dask's own loggers silent below CRITICAL within the block: a lost scheduler is told in
    one line (:func:`_ended`), not in the client's reconnection tracebacks."""
    import distributed  # noqa: F401  (its loggers exist once imported; each has its level)

    names = [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    loggers = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio", *names)]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)

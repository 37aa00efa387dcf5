"""The command-line options of animations and of splitting a batch, and the command's run.

``--frames A-B``, ``--shard K/N``, ``--workers N``, ``--dask ADDRESS|local:N``,
``--task-frames N``, ``--rerender``, ``--movie OUT.mp4`` and ``--fps F`` (the last two are
job keys, like ``movie`` and ``fps`` in a scene file); :func:`run_batch_command` renders the
jobs with :func:`.farm.run_batch` and prints its summary line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..plan.frames import parse_frame_range, parse_shard
from ..plan.jobs import RenderJob
from .farm import BatchOptions, run_batch

__all__ = ["add_farm_arguments", "run_batch_command"]


def add_farm_arguments(p: argparse.ArgumentParser) -> None:
    """Add the movie and work-splitting options to the ``render`` parser."""
    g = p.add_argument_group("movies and splitting the work")
    g.add_argument("--movie", type=Path, metavar="OUT.mp4", help="also assemble an H.264 movie")
    g.add_argument("--fps", type=float, metavar="F", help="the movie's frame rate (24)")
    g.add_argument(
        "--frames", dest="frame_range", metavar="A-B",
        help="render only images A to B of the batch (numbered from 0 over every [[render]])",
    )  # fmt: skip
    g.add_argument(
        "--shard", metavar="K/N", help="render only the K-th of N equal parts (K from 1)"
    )
    g.add_argument("--workers", type=int, default=1, metavar="N", help="N Blender processes")
    g.add_argument(
        "--dask", metavar="ADDRESS", help="render on a Dask cluster (tcp://host:8786 or local:N)"
    )
    g.add_argument(
        "--rerender", action="store_true", help="render frames again even where already rendered"
    )
    g.add_argument(
        "--task-frames", type=int, metavar="N", help="frames per Dask task (about 2 per worker)"
    )


def run_batch_command(args: argparse.Namespace, jobs: list[RenderJob]) -> int:
    """Render ``jobs`` as the options say; progress on stderr, the summary line on stdout."""
    options = BatchOptions(
        frames=parse_frame_range(args.frame_range) if args.frame_range is not None else None,
        shard=parse_shard(args.shard) if args.shard is not None else None,
        workers=args.workers,
        dask=args.dask,
        task_frames=args.task_frames,
        verbose=args.verbose,
        rerender=args.rerender,
    )
    line = run_batch(jobs, options, lambda text: print(text, file=sys.stderr, flush=True))
    print(line)
    return 0

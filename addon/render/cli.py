"""``label-volumes render``: headless batch renders of an atlas through the bpy module.

Every option of the command line can also be written in a TOML scene file (``--scene``), with
the same names (``camera_position = [x, y, z]``, ``structure = {"left_*" = "0.05"}``), and
several ``[[render]]`` tables that each override them: views, clip positions, turntables, all
rendered in one process. Paths on the command line are relative to the current folder, paths in
the scene file relative to the scene file's folder. The jobs themselves and their checks are
plain data in :mod:`..plan.jobs`; this module only reads arguments and TOML, and runs the
batch (:mod:`.batch`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

from ...convert.errors import ArgumentError
from ..plan.checks import resolve_series
from ..plan.frames import parse_frame_range, parse_shard
from ..plan.jobs import (
    COMPOSITINGS,
    DEFAULT_DEVICE,
    DEVICE_HELP,
    DEVICES,
    LEGEND_PLACES,
    OVERLAY_CORNERS,
    SHADINGS,
    TURNTABLE_AXIS_NAMES,
    VIEWS,
    RenderJob,
    image_paths,
)
from ..plan.looks import (
    DEFAULT_ALPHA,
    DEFAULT_SURFACE_ALPHA,
    DISPLAY_MODES,
)
from ..plan.output_paths import image_suffixes
from ..plan.presets import DEFAULT_PRESET, DEFAULT_SIZE, PRESET_NAMES, describe_preset
from ..plan.userdata.neurons import NEURON_COLORINGS
from ..plan.values import KEYS, all_at_once, job_from_values, job_problems
from ..plan.vtk_camera import DEFAULT_VIEW_ANGLE_DEG
from .batch import BatchOptions, run_batch

__all__ = ["add_render_parser", "batch_options", "jobs_from_args", "run_render"]


def add_render_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``render`` sub-command to the main parser."""
    p = sub.add_parser(
        "render",
        help="render an atlas (converted folder or label field) to an image with Cycles",
        description="Render a converted atlas folder or a label field headless with Cycles. "
        "Coordinates are world mm of the atlas, as in VTK.",
    )
    _add_source_and_output(p)
    _add_look(p)
    _add_clip_and_camera(p)
    _add_film_and_files(p)
    _add_figure(p)
    _add_user_data(p)
    add_farm_arguments(p)
    p.set_defaults(run=run_render, parser=p)


def _add_source_and_output(p: argparse.ArgumentParser) -> None:
    """What to render and where: the atlas or label field, its table, the image and its size."""
    p.add_argument("source", type=Path, nargs="?", help="converted folder or label field")
    p.add_argument(
        "-o", "--output", type=Path, metavar="OUT.png",
        help=f"the image to write; its extension names the format ({image_suffixes()})",
    )  # fmt: skip
    p.add_argument("--colors", type=Path, metavar="TABLE", help="colour table for a label field")
    p.add_argument(
        "--size", type=int, nargs=2, metavar=("W", "H"), help="pixels ({} {})".format(*DEFAULT_SIZE)
    )


def _add_look(p: argparse.ArgumentParser) -> None:
    """How it looks: samples, preset, shading, compositing, opacity, per-structure specs."""
    p.add_argument("--samples", type=int, metavar="N", help="samples per pixel (preset's)")
    p.add_argument(
        "--device",
        choices=DEVICES,
        help=f"where to render (default {DEFAULT_DEVICE}): "
        + "; ".join(f"{d}: {h}" for d, h in DEVICE_HELP.items()),
    )
    p.add_argument(
        "--preset",
        choices=PRESET_NAMES,
        help=f"default {DEFAULT_PRESET}; "
        + "; ".join(f"{name}: {describe_preset(name)}" for name in PRESET_NAMES),
    )
    p.add_argument(
        "--shading",
        choices=SHADINGS,
        help="emission (VTK, default); lit: lit by the scene's sun lights and world with "
        "shadows, at about emission's cost (a precomputed light grid); lit-traced: the same "
        "path-traced (the preset's lit samples, slower)",
    )
    p.add_argument(
        "--compositing",
        choices=COMPOSITINGS,
        help="blend colours in linear light (default, physically right) or on display values "
        "as VTK 5 did (darker where structures are semi-transparent)",
    )
    p.add_argument(
        "--opacity", type=float, metavar="A",
        help=f"opacity per unit distance (default {DEFAULT_ALPHA:g})",
    )  # fmt: skip
    p.add_argument(
        "--unit-distance", type=float, metavar="D",
        help="in mm (default: the atlas's voxel size, the cube root of a voxel's volume, as "
        "recorded in its atlas.json)",
    )  # fmt: skip
    p.add_argument("--edge", type=float, metavar="S", help="edge emphasis 0..1 (default 0)")
    p.add_argument(
        "--structure",
        action="append",
        metavar="SELECTOR=SPEC",
        help="per structure: SELECTOR a label, a name, acronym or glob, or NAME/** (a structure "
        "and everything below it in the atlas's hierarchy); SPEC comma-separated: an opacity, "
        "hidden, visible, #rrggbb, not-clipped, clipped, volume, surface, both, surface:A (a "
        "surface of opacity A) (e.g. 'left_*'=0.05, 17=hidden, 'cortex*'=surface:0.3, "
        "'Isocortex/**'=0.05)",
    )
    p.add_argument(
        "--look", choices=DISPLAY_MODES,
        help="what every structure shows: volume (default), surface (meshes, made from the "
        "label field where the atlas has none) or both",
    )  # fmt: skip
    p.add_argument(
        "--surface-opacity", type=float, metavar="A",
        help=f"every surface's opacity 0..1 (default {DEFAULT_SURFACE_ALPHA:g})",
    )  # fmt: skip


def _add_clip_and_camera(p: argparse.ArgumentParser) -> None:
    """Clip planes and box, the VTK camera or a standard view."""
    p.add_argument(
        "--clip-plane",
        type=float,
        nargs=6,
        action="append",
        metavar=("OX", "OY", "OZ", "NX", "NY", "NZ"),
        help="keep the side the normal points into, like a VTK plane (repeatable)",
    )
    box = ("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX")
    p.add_argument("--clip-box", type=float, nargs=6, metavar=box, help="keep the inside")
    p.add_argument("--clip-box-invert", action="store_true", default=None, help="keep outside")
    xyz = ("X", "Y", "Z")
    p.add_argument("--camera-position", type=float, nargs=3, metavar=xyz, help="mm")
    p.add_argument("--camera-focal-point", type=float, nargs=3, metavar=xyz, help="mm")
    p.add_argument("--camera-view-up", type=float, nargs=3, metavar=xyz, help="direction")
    p.add_argument(
        "--camera-view-angle", type=float, metavar="DEG",
        help=f"vertical ({DEFAULT_VIEW_ANGLE_DEG:g})",
    )  # fmt: skip
    p.add_argument(
        "--view",
        choices=VIEWS,
        help="a standard anatomical view instead of camera coordinates",
    )


def _add_film_and_files(p: argparse.ArgumentParser) -> None:
    """The turntable, background or transparent film, the saved scene, TOML jobs, verbosity."""
    p.add_argument("--turntable", type=int, metavar="N", help="N frames of one revolution")
    p.add_argument(
        "--turntable-axis",
        choices=TURNTABLE_AXIS_NAMES,
        help="what the turntable turns about: the view up (default; from --view superior that "
        "is the front-to-back axis) or an axis of the subject (superior-inferior: the "
        "vertical, whatever the view)",
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--background", type=float, nargs=3, metavar=("R", "G", "B"), help="0..1 (white)"
    )
    group.add_argument("--transparent", action="store_true", default=None, help="alpha film")
    p.add_argument("--save-blend", type=Path, metavar="FILE", help="also save the .blend")
    p.add_argument("--scene", type=Path, metavar="FILE.toml", help="render jobs from TOML")
    p.add_argument(
        "--verbose", action="store_true", help="also show Blender's own output (render log)"
    )


def _add_figure(p: argparse.ArgumentParser) -> None:
    """Overlays for figures (drawn into the PNG, and with --svg as an SVG beside it) and the
    orthographic camera."""
    g = p.add_argument_group("figures")
    g.add_argument(
        "--scale-bar", nargs="?", const="auto", metavar="MM|auto",
        help="a scale bar of MM mm (auto, the default: 1, 2 or 5 x 10^k near a fifth of the "
        "width); true at the focal point's depth, exact with --orthographic",
    )  # fmt: skip
    g.add_argument(
        "--legend", nargs="?", const="*", metavar="SELECTOR",
        help="a swatch and name for each visible structure, or those SELECTOR picks "
        "(comma-separated; a group is listed by its name)",
    )  # fmt: skip
    g.add_argument("--annotate", metavar="SELECTOR",
                   help="label the structures SELECTOR picks, with leader lines")  # fmt: skip
    g.add_argument("--axes", action="store_true", default=None,
                   help="an orientation triad with anatomical letters (R/L, A/P, S/I)")  # fmt: skip
    for name, default in (("scale-bar", "bottom-right"), ("axes", "bottom-left")):
        g.add_argument(f"--{name}-corner", choices=OVERLAY_CORNERS, help=f"({default})")
    g.add_argument("--legend-corner", choices=LEGEND_PLACES,
                   help="(top-right; beside: right of the picture, the image widened)")  # fmt: skip
    g.add_argument("--svg", action="store_true", default=None,
                   help="also write the overlays as NAME.svg, the render embedded")  # fmt: skip
    g.add_argument("--overlay-color", metavar="#RRGGBB",
                   help="the overlays' colour (black or white, by the background)")  # fmt: skip
    g.add_argument("--time", type=int, metavar="T",
                   help="a series: only time point T (from 0; default: a frame each)")  # fmt: skip
    g.add_argument("--hemisphere", choices=("left", "right"),
                   help="only that hemisphere, by the atlas's map (BrainGlobe)")  # fmt: skip
    g.add_argument("--orthographic", action="store_true", default=None,
                   help="a parallel projection (VTK's ParallelProjection)")  # fmt: skip
    g.add_argument("--parallel-scale", type=float, metavar="MM",
                   help="with --orthographic: mm from the centre to the top edge (default: "
                   "what the perspective view shows at its focal point)")  # fmt: skip


def _add_user_data(p: argparse.ArgumentParser) -> None:
    """Your data in the atlas: points (cells) as spheres, SWC neurons as tubes."""
    g = p.add_argument_group("your data in the atlas")
    g.add_argument("--points", type=Path, action="append", metavar="FILE",
                   help="spheres at x, y, z (atlas mm) of a CSV with a header or a .npy/.npz; "
                   "optional group, color (#rrggbb), radius (mm) columns (repeatable)")  # fmt: skip
    g.add_argument("--point-radius", type=float, metavar="MM",
                   help="radius of points without one (1/400 of the atlas's diagonal)")  # fmt: skip
    g.add_argument("--neurons", type=Path, nargs="+", action="extend", metavar="FILE.swc",
                   help="SWC neurons as tubes of their radius (repeatable)")  # fmt: skip
    g.add_argument("--neuron-scale", type=float, metavar="S",
                   help="times SWC coordinates and radii (1; 0.001 for files in um)")  # fmt: skip
    g.add_argument("--neuron-color", choices=NEURON_COLORINGS,
                   help="a colour per neuron (default) or per compartment type")  # fmt: skip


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
        "--rerender",
        action="store_true",
        help="render frames (and a --scene batch's stills) again even where already rendered",
    )
    g.add_argument(
        "--fail-fast",
        action="store_true",
        help="stop at the first job that fails (default: render the other jobs, list the "
        "failures and exit 1)",
    )
    g.add_argument(
        "--task-frames", type=int, metavar="N", help="frames per Dask task (about 2 per worker)"
    )


def jobs_from_args(args: argparse.Namespace) -> list[RenderJob]:
    """The render jobs the command line (and its --scene file) asks for, all checked.

    Raises ArgumentError (exit code 2) on any bad value, and where two images (or saved
    scenes) would go to the same file.
    """
    cwd = Path.cwd()
    cli = {k: getattr(args, k) for k in KEYS if getattr(args, k, None) is not None}
    for key, value in cli.items():  # command-line paths: from the current folder
        if KEYS[key] == "path":
            cli[key] = cwd / Path(value).expanduser()
        elif KEYS[key] == "paths":
            cli[key] = [cwd / Path(v).expanduser() for v in value]
    if args.scene is None:
        jobs = [job_from_values(cli, cwd, "command line")]
        resolve_series(jobs[0], "command line")
    else:
        jobs = _scene_jobs(cwd / args.scene, cli)
        for n, job in enumerate(jobs, start=1):
            resolve_series(job, f"{args.scene} [[render]] {n}")
    _check_distinct(jobs)
    return jobs


def _scene_jobs(path: Path, cli: dict[str, Any]) -> list[RenderJob]:
    scene = _read_scene(path)
    base = {k.replace("-", "_"): v for k, v in scene.items() if k != "render"}
    entries = scene.get("render", [{}])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ArgumentError(f"{path}: render must be [[render]] tables")
    entries = entries or [{}]
    for key, option in (("output", "-o/--output"), ("save_blend", "--save-blend")):
        if key in cli and len(entries) > 1:
            raise ArgumentError(
                f"{option} names one file, but {path} has {len(entries)} [[render]] tables: "
                f"write {key} in each table instead"
            )
    jobs, problems = [], []
    for n, entry in enumerate(entries, start=1):  # every table checked, all problems listed
        values = {**base, **{k.replace("-", "_"): v for k, v in entry.items()}, **cli}
        where = f"{path} [[render]] {n}"
        job, found = job_problems(values, base_dir=path.parent, where=where)
        jobs.append(job)
        problems += [e if str(e).startswith(where) else type(e)(f"{where}: {e}") for e in found]
    if problems:
        raise all_at_once(problems)
    return jobs


def _read_scene(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArgumentError(f"scene file not found: {path}") from None
    except IsADirectoryError:
        raise ArgumentError(f"scene file {path} is a folder") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ArgumentError(f"{path}: not valid TOML: {exc}") from None


def _check_distinct(jobs: list[RenderJob]) -> None:
    """No image and no saved scene is written twice by one batch."""
    seen: dict[Path, int] = {}
    for n, job in enumerate(jobs, start=1):
        files = image_paths(job) + ([job.save_blend] if job.save_blend is not None else [])
        for path in files:
            key = Path(os.path.abspath(path))
            if key in seen:
                which = f"jobs {seen[key]} and {n}" if seen[key] != n else f"job {n}"
                raise ArgumentError(
                    f"{path} would be written twice ({which}): give each its own file"
                )
            seen[key] = n


# ---------------------------------------------------------------------------- running


def batch_options(args: argparse.Namespace) -> BatchOptions:
    """How the command line asks the batch to run, checked (ArgumentError) before any job is
    read or planned."""
    options = BatchOptions(
        frames=parse_frame_range(args.frame_range) if args.frame_range is not None else None,
        shard=parse_shard(args.shard) if args.shard is not None else None,
        workers=args.workers,
        dask=args.dask,
        task_frames=args.task_frames,
        verbose=args.verbose,
        rerender=args.rerender,
        fail_fast=args.fail_fast,
        resume_stills=args.scene is not None,
    )
    options.check()
    return options


def run_render(args: argparse.Namespace) -> int:
    """Entry point of ``label-volumes render``: progress on stderr, the summary line on
    stdout."""
    options = batch_options(args)
    jobs = jobs_from_args(args)
    result = run_batch(jobs, options, _say_on_stderr)
    print(result.summary)
    if not result.failures:
        return 0
    n = len(result.failures)
    print(f"label-volumes: error: {n} job{'s' if n > 1 else ''} of {len(jobs)} failed, the "
          "others rendered:", file=sys.stderr)  # fmt: skip
    for line in result.failures:
        print(f"  {line}", file=sys.stderr)
    print("  (once fixed, run the same command again: animation frames already rendered are "
          "skipped; --fail-fast stops at the first failure)", file=sys.stderr)  # fmt: skip
    return 1


def _say_on_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)

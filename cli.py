"""The ``label-volumes`` command line (also ``python -m label_volumes``).

``label-volumes convert`` needs no Blender; ``label-volumes render`` runs Blender headless
through the bpy module. Domain errors print one line and exit 1; bad arguments exit 2.
``convert`` and ``mesh`` run through the Python API (:func:`.api.convert`, :func:`.api.mesh`),
``render`` through the batch that :func:`.api.render` runs too: one path for both.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from . import __version__, api
from .addon.compat import forget_inherited_ocio
from .addon.render.cli import add_render_parser
from .convert.errors import LabelVolumesError
from .convert.grids.smoothing import DEFAULT_SMOOTH
from .convert.labelcheck import INSIST_FLAG
from .convert.mesh.extract import DEFAULT_MESH_SMOOTHING
from .convert.mesh.files import DEFAULT_FORMAT
from .convert.mesh.files import FORMATS as MESH_FORMATS
from .convert.readers import SUFFIXES, formats_help

PROG = "label-volumes"


def _path(text: str) -> Path:
    """A path argument; an empty one (``-o ""``) is refused rather than read as ``.``."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    return Path(text)


def _label_field_arguments(
    p: argparse.ArgumentParser, verb: str, *, input_help: str, output_help: str, force_help: str,
    several: bool = False,
) -> None:  # fmt: skip
    """The options of the sub-commands that read a label field (``convert``, ``mesh``);
    ``several``: the input may be several files (a series the shell expanded from a pattern)."""
    p.add_argument("input", type=_path, nargs="+" if several else None, help=input_help)
    p.add_argument("--colors", type=_path, metavar="TABLE", help="colour table (auto-detected)")
    p.add_argument("-o", "--output", type=_path, required=True, metavar="OUT", help=output_help)
    p.add_argument("--labels", metavar="LIST", help=f"{verb} only these, e.g. 1,4,10-20")
    p.add_argument("--force", action="store_true", help=force_help)
    p.add_argument(
        INSIST_FLAG,
        action="store_true",
        help=f"{verb} even a field that looks like an intensity image (MRI/CT)",
    )


def _convert_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="label field -> one OpenVDB density grid per structure + atlas.json",
        description=textwrap.fill(
            f"Convert a label field ({' '.join(SUFFIXES)}) into one sparse, anti-aliased "
            "OpenVDB density grid per structure plus a JSON manifest."
        ),
        epilog="formats:\n" + formats_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _label_field_arguments(
        p,
        "convert",
        input_help="the label field (a file, a BrainGlobe or OME-Zarr folder), or one over time: "
        "a 4D NIfTI, an OME-Zarr image with a t axis, a quoted pattern ('seg_t*.nii.gz') or "
        "its files",
        output_help="folder",
        force_help="replace a non-empty output folder",
        several=True,
    )
    p.add_argument(
        "--smooth",
        type=float,
        metavar="SIGMA",
        default=DEFAULT_SMOOTH,
        help="anti-aliasing sigma in voxels, 0 for hard edges (default %(default)s)",
    )
    p.add_argument("--combined", action="store_true", help="also write atlas.vdb, all grids")
    p.add_argument(
        "--half", action="store_true", help="store 16-bit floats (files about a quarter smaller)"
    )
    p.add_argument(
        "--level-set",
        action="store_true",
        help="also a narrow-band signed distance grid 'surface' per structure (zero at its "
        "voxels' boundary, negative inside: keeps thin structures an iso-0.5 surface drops)",
    )
    _level_options(p)
    p.add_argument(
        "--meshes",
        nargs="?",
        const=DEFAULT_FORMAT,
        choices=MESH_FORMATS,
        metavar="FORMAT",
        help=f"also write surface meshes into OUT/meshes ({', '.join(MESH_FORMATS)}; default "
        f"{DEFAULT_FORMAT})",
    )
    _mesh_options(p)
    p.add_argument(
        "--time-step",
        type=float,
        metavar="SECONDS",
        help="a label field over time: seconds between its time points (default: a 4D NIfTI's "
        "or OME-Zarr t axis' own, else 1)",
    )
    p.set_defaults(run=_run_convert)


def _level_options(p: argparse.ArgumentParser) -> None:
    """The pyramid level options ``convert`` and ``mesh`` share (one of them)."""
    level = p.add_mutually_exclusive_group()
    level.add_argument("--level", type=int, metavar="N", help="OME-Zarr: read pyramid level N")
    level.add_argument(
        "--voxel-size",
        type=float,
        metavar="MM",
        help="OME-Zarr: read the coarsest level with voxels of at most MM mm (default: the "
        "finest level that fits $LABEL_VOLUMES_LEVEL_BUDGET_GB, 4 GB)",
    )


def _mesh_options(p: argparse.ArgumentParser) -> None:
    """The options ``convert --meshes`` and ``mesh`` share."""
    p.add_argument(
        "--mesh-smoothing",
        type=int,
        metavar="N",
        default=DEFAULT_MESH_SMOOTHING,
        help="windowed-sinc smoothing iterations, 0 for voxel steps (default %(default)s)",
    )
    p.add_argument(
        "--decimate",
        type=float,
        metavar="F",
        help="keep about this fraction of the triangles (0..1), boundaries stay shared",
    )


def _mesh_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mesh",
        help="label field -> one surface mesh per structure (glb, ply, stl, obj)",
        description="Surface meshes of every structure, with boundaries neighbours share "
        "exactly, in world mm (glb: metres and glTF's axes, so importers put them where the "
        "volumes are). OUT is a folder, or a .glb file.",
    )
    _label_field_arguments(
        p,
        "mesh",
        input_help="the label field (a file, a BrainGlobe or OME-Zarr folder)",
        output_help="folder or .glb",
        force_help="replace an existing output",
    )
    p.add_argument("--format", choices=MESH_FORMATS, default=DEFAULT_FORMAT, help="(default glb)")
    _level_options(p)
    _mesh_options(p)
    p.set_defaults(run=_run_mesh)


def _say(line: str) -> None:
    """A line ``convert`` or ``mesh`` says (a reader's note, ``warning: ...``) on stderr."""
    print(line, file=sys.stderr)


def _run_mesh(args: argparse.Namespace) -> int:
    result = api.mesh(
        args.input,
        args.output,
        colors=args.colors,
        labels=args.labels,
        format=args.format,
        mesh_smoothing=args.mesh_smoothing,
        decimate=args.decimate,
        force=args.force,
        treat_as_labels=args.treat_as_labels,
        level=args.level,
        voxel_size=args.voxel_size,
        say=_say,
    )
    print(result.summary())
    return 0


def _run_convert(args: argparse.Namespace) -> int:
    from .convert.progress import terminal_progress

    api.convert(
        _one_or_several(args.input),
        args.output,
        colors=args.colors,
        smooth=args.smooth,
        labels=args.labels,
        combined=args.combined,
        half=args.half,
        level_set=args.level_set,
        force=args.force,
        treat_as_labels=args.treat_as_labels,
        level=args.level,
        voxel_size=args.voxel_size,
        meshes=args.meshes,
        mesh_smoothing=args.mesh_smoothing,
        decimate=args.decimate,
        time_step=args.time_step,
        say=_say,
        progress=terminal_progress("converting"),
        summary=print,
    )
    return 0


def _one_or_several(inputs: list[Path]) -> Path | list[Path]:
    """The input, or a series' files (several: the shell's expansion of an unquoted pattern)."""
    return inputs[0] if len(inputs) == 1 else inputs


def _info_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "info",
        help="what an atlas or label field holds: labels, names, voxels, bounds (no Blender)",
        description=textwrap.fill(
            "Show what a converted folder or a label field (a file, a BrainGlobe or OME-Zarr "
            "folder) holds, without converting it: labels, names, acronyms, the hierarchy as "
            "an indented tree, voxel counts, world bounds in mm, units and space."
        ),
    )
    p.add_argument("input", type=_path, nargs="+", help="a converted folder or a label field")
    p.add_argument("--json", action="store_true", help="print one JSON document instead")
    p.add_argument("--colors", type=_path, metavar="TABLE", help="colour table (auto-detected)")
    _level_options(p)
    p.set_defaults(run=_run_info)


def _run_info(args: argparse.Namespace) -> int:
    import json

    from .convert.info import atlas_info

    info = atlas_info(
        _one_or_several(args.input),
        colors=args.colors,
        level=args.level,
        voxel_size=args.voxel_size,
        warn=lambda message: _say(f"warning: {message}"),
    )
    print(json.dumps(info.to_json(), indent=1) if args.json else "\n".join(info.lines()))
    return 0


def _cache_parser(sub: argparse._SubParsersAction) -> None:
    from .convert.cache import CACHE_ENV, CAP_ENV, DEFAULT_MAX_GB

    p = sub.add_parser(
        "cache",
        help="list or clear the atlases converted for direct renders",
        description=textwrap.fill(
            "Label fields rendered or imported directly are converted once into a cache "
            f"(${CACHE_ENV}, else ~/.cache/label-volumes/atlases). After each conversion the "
            f"least recently used atlases are removed until it fits ${CAP_ENV} "
            f"(default {DEFAULT_MAX_GB:g} GB; 0: no cap)."
        ),
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    actions.add_parser("list", help="folder, source, size and last use of each atlas")
    clear = actions.add_parser("clear", help="remove every atlas, or those unused for DAYS")
    clear.add_argument(
        "--older-than",
        type=float,
        metavar="DAYS",
        help="only the atlases unused for more than DAYS days",
    )
    p.set_defaults(run=_run_cache)


def _run_cache(args: argparse.Namespace) -> int:
    import time

    from .convert import cache

    root = cache.cache_root()
    if args.action == "clear":
        removed = cache.clear(args.older_than)
        mb = sum(e.bytes for e in removed) / 1e6
        print(f"removed {_atlases(len(removed))} ({mb:.1f} MB) from {root}")
        return 0
    found = cache.entries()
    cap = cache.max_bytes()
    cap_text = f"cap {cap / 1e9:g} GB" if cap is not None else "no cap"
    total = sum(e.bytes for e in found) / 1e6
    width = max((len(e.folder.name) for e in found), default=0)
    if found:
        print(f"{'FOLDER':<{width}}  {'SIZE':>11}  {'LAST USE':<16}  SOURCE")
    for e in found:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.last_used))
        print(f"{e.folder.name:<{width}}  {e.bytes / 1e6:8.1f} MB  {when}  {e.source or '?'}")
    print(f"{_atlases(len(found))}, {total:.1f} MB in {root} ({cap_text}, ${cache.CAP_ENV})")
    return 0


def _atlases(n: int) -> str:
    return f"{n} atlas" if n == 1 else f"{n} atlases"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors naming the sub-command (exit 2), not its whole usage."""

    #: The sub-commands' parsers by name (set by :func:`build_parser`).
    commands: dict[str, argparse.ArgumentParser]

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> _Parser:
    """The argument parser of every sub-command (sub-parsers share the parser class)."""
    parser = _Parser(
        prog=PROG,
        description="The label-volumes command line (also python -m label_volumes): convert "
        "label fields, make meshes, render them with Blender, manage the cache.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    parser.commands = sub.choices
    _convert_parser(sub)
    _mesh_parser(sub)
    _info_parser(sub)
    _cache_parser(sub)
    add_render_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    As the process's own entry (``argv`` None: the ``label-volumes`` command, ``python -m``)
    a process that loaded Blender ends at once with that code once its streams are flushed:
    Blender's exit would print its stored reports and "Not freed memory blocks" on stdout
    after the summary line, and spend time freeing what the process gives back anyway."""
    code = _main(argv)
    if argv is None and "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    forget_inherited_ocio()  # started by a process with bpy 5.2 imported: keep stdout clean
    # --debug is accepted anywhere on the line, also after the sub-command.
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # name the sub-command whose options these are not
        parser.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    previous = signal.signal(signal.SIGTERM, _terminated)  # a batch system's cancel
    try:
        return args.run(args)
    except LabelVolumesError as exc:
        if debug:
            raise
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 1)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if debug:
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(f"{PROG}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminated(signum: int, frame: object) -> None:
    """SIGTERM (SLURM's cancel or time-out, kill) unwinds like Ctrl-C: partial output goes."""
    raise KeyboardInterrupt


if __name__ == "__main__":
    raise SystemExit(main())

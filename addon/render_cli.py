"""``label-volumes render``: headless batch renders of an atlas through the bpy module.

Every option of the command line can also be written in a TOML scene file (``--scene``), with
the same names (``camera_position = [x, y, z]``, ``structure = {"left_*" = "0.05"}``), and
several ``[[render]]`` tables that each override them: views, clip positions, turntables, all
rendered in one process.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..convert.errors import InputError, LabelVolumesError

SHADINGS = ("emission", "lit")
COMPOSITINGS = ("linear", "display")
PRESET_NAMES = ("draft", "final")


class RenderArgumentError(LabelVolumesError):
    """A render argument or scene-file value is wrong (exit code 2, like argparse's errors)."""

    exit_code = 2


@dataclass
class StructureSpec:
    """What ``--structure SELECTOR=SPEC`` sets on the structures it selects."""

    selector: str
    alpha: float | None = None
    visible: bool | None = None
    color: tuple[float, float, float] | None = None
    clipped: bool | None = None


@dataclass
class RenderJob:
    """One image: the atlas, its look, clip objects, camera and render settings."""

    source: Path
    output: Path
    colors: Path | None = None
    size: tuple[int, int] = (800, 800)
    samples: int | None = None
    preset: str = "final"
    shading: str = "emission"
    compositing: str = "linear"
    opacity: float = 0.25
    unit_distance: float = 1.0
    edge: float = 0.0
    structures: list[StructureSpec] = field(default_factory=list)
    clip_planes: list[tuple[float, ...]] = field(default_factory=list)
    clip_box: tuple[float, ...] | None = None
    clip_box_invert: bool = False
    camera_position: tuple[float, float, float] | None = None
    camera_focal_point: tuple[float, float, float] | None = None
    camera_view_up: tuple[float, float, float] | None = None
    camera_view_angle: float = 30.0
    view: str | None = None
    turntable: int = 0
    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    transparent: bool = False
    save_blend: Path | None = None


# ---------------------------------------------------------------------------- parsing


def parse_structure_spec(text: str) -> StructureSpec:
    """Parse ``SELECTOR=SPEC``; SPEC is comma-separated: an opacity, ``hidden``/``visible``,
    a colour ``#rrggbb``, ``not-clipped``/``clipped``."""
    selector, sep, spec = text.rpartition("=")
    if not sep or not selector.strip() or not spec.strip():
        raise RenderArgumentError(
            f"--structure {text!r}: expected SELECTOR=SPEC, e.g. 'left_*'=0.05 or 17=hidden"
        )
    out = StructureSpec(selector.strip())
    for item in (part.strip().lower() for part in spec.split(",")):
        if item in ("hidden", "hide"):
            out.visible = False
        elif item in ("visible", "show", "shown"):
            out.visible = True
        elif item in ("not-clipped", "unclipped", "noclip"):
            out.clipped = False
        elif item == "clipped":
            out.clipped = True
        elif item.startswith("#") and len(item) == 7:
            try:
                out.color = tuple(int(item[n : n + 2], 16) / 255 for n in (1, 3, 5))
            except ValueError:
                raise RenderArgumentError(f"--structure {text!r}: bad colour {item!r}") from None
        else:
            try:
                alpha = float(item)
            except ValueError:
                raise RenderArgumentError(
                    f"--structure {text!r}: {item!r} is not an opacity, hidden, visible, "
                    "#rrggbb, clipped or not-clipped"
                ) from None
            if not 0.0 <= alpha <= 1.0:
                raise RenderArgumentError(f"--structure {text!r}: opacity must be in 0..1")
            out.alpha = alpha
    return out


def add_render_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``render`` sub-command to the main parser."""
    p = sub.add_parser(
        "render",
        help="render an atlas (converted folder or label field) to PNG with Cycles",
        description="Render a converted atlas folder or a label field headless with Cycles. "
        "Coordinates are world mm of the atlas, as in VTK.",
    )
    p.add_argument("source", type=Path, nargs="?", help="converted folder or label field")
    p.add_argument("-o", "--output", type=Path, metavar="OUT.png", help="the PNG to write")
    p.add_argument("--colors", type=Path, metavar="TABLE", help="colour table for a label field")
    p.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="pixels (800 800)")
    p.add_argument("--samples", type=int, metavar="N", help="samples per pixel (preset's)")
    p.add_argument("--preset", choices=PRESET_NAMES, help="draft or final (default final)")
    p.add_argument("--shading", choices=SHADINGS, help="emission (VTK, default) or lit")
    p.add_argument(
        "--compositing",
        choices=COMPOSITINGS,
        help="blend colours in linear light (default, physically right) or on display values "
        "as VTK 5 did (darker where structures are semi-transparent)",
    )
    p.add_argument("--opacity", type=float, metavar="A", help="opacity per unit distance")
    p.add_argument("--unit-distance", type=float, metavar="D", help="in mm (default 1)")
    p.add_argument("--edge", type=float, metavar="S", help="edge emphasis 0..1 (default 0)")
    p.add_argument(
        "--structure",
        action="append",
        metavar="SELECTOR=SPEC",
        help="per structure: SELECTOR a label, name or glob; SPEC comma-separated: an opacity, "
        "hidden, visible, #rrggbb, not-clipped, clipped (e.g. 'left_*'=0.05, 17=hidden)",
    )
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
    p.add_argument("--camera-view-angle", type=float, metavar="DEG", help="vertical (30)")
    p.add_argument(
        "--view",
        choices=("anterior", "posterior", "left", "right", "superior", "inferior"),
        help="a standard anatomical view instead of camera coordinates",
    )
    p.add_argument("--turntable", type=int, metavar="N", help="N frames around the view up")
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--background", type=float, nargs=3, metavar=("R", "G", "B"), help="0..1 (white)"
    )
    group.add_argument("--transparent", action="store_true", default=None, help="alpha film")
    p.add_argument("--save-blend", type=Path, metavar="FILE", help="also save the .blend")
    p.add_argument("--scene", type=Path, metavar="FILE.toml", help="render jobs from TOML")
    p.set_defaults(run=run_render, parser=p)


_CLI_KEYS = {
    "source", "output", "colors", "size", "samples", "preset", "shading", "compositing", "opacity",
    "unit_distance", "edge", "structure", "clip_plane", "clip_box", "clip_box_invert",
    "camera_position", "camera_focal_point", "camera_view_up", "camera_view_angle", "view",
    "turntable", "background", "transparent", "save_blend",
}  # fmt: skip


def jobs_from_args(args: argparse.Namespace) -> list[RenderJob]:
    """The render jobs the command line (and its --scene file) asks for."""
    cli = {k: getattr(args, k) for k in _CLI_KEYS if getattr(args, k, None) is not None}
    if args.scene is None:
        return [_job(cli, base_dir=Path.cwd(), where="command line")]
    scene = _read_scene(args.scene)
    base = {k.replace("-", "_"): v for k, v in scene.items() if k != "render"}
    unknown = set(base) - _CLI_KEYS
    if unknown:
        raise RenderArgumentError(f"{args.scene}: unknown keys {sorted(unknown)}")
    entries = scene.get("render") or [{}]
    jobs = []
    for n, entry in enumerate(entries, start=1):
        entry = {k.replace("-", "_"): v for k, v in entry.items()}
        unknown = set(entry) - _CLI_KEYS
        if unknown:
            raise RenderArgumentError(
                f"{args.scene}: [[render]] {n}: unknown keys {sorted(unknown)}"
            )
        merged = {**base, **entry, **cli}
        jobs.append(_job(merged, base_dir=args.scene.parent, where=f"{args.scene} [[render]] {n}"))
    return jobs


def _read_scene(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RenderArgumentError(f"scene file not found: {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RenderArgumentError(f"{path}: not valid TOML: {exc}") from None


def _job(values: dict[str, Any], base_dir: Path, where: str) -> RenderJob:
    def path(key: str) -> Path | None:
        v = values.get(key)
        if v is None:
            return None
        p = Path(v)
        return p if p.is_absolute() else base_dir / p

    def vec(key: str, n: int) -> tuple[float, ...] | None:
        v = values.get(key)
        if v is None:
            return None
        try:
            t = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            t = ()
        if len(t) != n or not all(math.isfinite(x) for x in t):
            raise RenderArgumentError(f"{where}: {key} needs {n} numbers, got {v!r}")
        return t

    if values.get("source") is None:
        raise RenderArgumentError(f"{where}: SOURCE (a converted folder or label field) is needed")
    if values.get("output") is None:
        raise RenderArgumentError(f"{where}: -o/--output OUT.png is needed")
    structures_raw = values.get("structure") or []
    if isinstance(structures_raw, dict):  # TOML: structure = {"left_*" = "0.05"}
        structures_raw = [f"{k}={v}" for k, v in structures_raw.items()]
    planes = values.get("clip_plane") or []
    if planes and not isinstance(planes[0], list | tuple):
        planes = [planes]
    job = RenderJob(
        source=path("source"),
        output=path("output"),
        colors=path("colors"),
        structures=[parse_structure_spec(str(s)) for s in structures_raw],
        clip_planes=[_vec6(p, where) for p in planes],
        clip_box=vec("clip_box", 6),
        camera_position=vec("camera_position", 3),
        camera_focal_point=vec("camera_focal_point", 3),
        camera_view_up=vec("camera_view_up", 3),
        save_blend=path("save_blend"),
    )
    size = vec("size", 2)
    if size is not None:
        if min(size) < 1 or max(size) > 16384 or any(s != int(s) for s in size):
            raise RenderArgumentError(f"{where}: size must be two whole numbers 1..16384")
        job.size = (int(size[0]), int(size[1]))
    numbers = {"samples": int, "turntable": int, "opacity": float, "unit_distance": float,
               "edge": float, "camera_view_angle": float}  # fmt: skip
    for key, kind in numbers.items():
        if values.get(key) is not None:
            try:
                setattr(job, key, kind(values[key]))
            except (TypeError, ValueError):
                raise RenderArgumentError(f"{where}: {key} must be a number") from None
    for key, choices in (("preset", PRESET_NAMES), ("shading", SHADINGS),
                         ("compositing", COMPOSITINGS)):  # fmt: skip
        if values.get(key) is not None:
            if values[key] not in choices:
                raise RenderArgumentError(f"{where}: {key} must be one of {', '.join(choices)}")
            setattr(job, key, values[key])
    job.view = values.get("view")
    job.clip_box_invert = bool(values.get("clip_box_invert", False))
    job.transparent = bool(values.get("transparent", False))
    background = vec("background", 3)
    if background is not None:
        job.background = background
    _check(job, where)
    return job


def _vec6(v: Any, where: str) -> tuple[float, ...]:
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        t = ()
    if len(t) != 6:
        raise RenderArgumentError(f"{where}: clip_plane needs OX OY OZ NX NY NZ, got {v!r}")
    if not any(t[3:]):
        raise RenderArgumentError(f"{where}: clip plane normal must not be zero")
    return t


def _check(job: RenderJob, where: str) -> None:
    if not 0.0 <= job.opacity <= 1.0:
        raise RenderArgumentError(f"{where}: --opacity must be in 0..1, got {job.opacity}")
    if job.unit_distance <= 0:
        raise RenderArgumentError(f"{where}: --unit-distance must be > 0 mm")
    if not 0.0 <= job.edge <= 1.0:
        raise RenderArgumentError(f"{where}: --edge must be in 0..1")
    if job.samples is not None and job.samples < 1:
        raise RenderArgumentError(f"{where}: --samples must be at least 1")
    if job.turntable < 0:
        raise RenderArgumentError(f"{where}: --turntable must be >= 0")
    if not 0.0 < job.camera_view_angle < 180.0:
        raise RenderArgumentError(f"{where}: --camera-view-angle must be in (0, 180) degrees")
    if not all(0.0 <= c <= 1.0 for c in job.background):
        raise RenderArgumentError(f"{where}: --background takes display values 0..1")
    if job.clip_box is not None:
        b = job.clip_box
        if not (b[0] < b[1] and b[2] < b[3] and b[4] < b[5]):
            raise RenderArgumentError(f"{where}: --clip-box needs XMIN < XMAX, YMIN < YMAX, ...")
    if job.output.suffix.lower() != ".png":
        raise RenderArgumentError(f"{where}: the output must be a .png file")
    if not job.source.exists():
        raise InputError(f"source not found: {job.source}")
    if job.colors is not None and not job.colors.is_file():
        raise InputError(f"colour table not found: {job.colors}")


# ---------------------------------------------------------------------------- running


def run_render(args: argparse.Namespace) -> int:
    """Entry point of ``label-volumes render``."""
    jobs = jobs_from_args(args)
    from .scene_build import render_jobs

    start = time.perf_counter()
    written = render_jobs(jobs, report=lambda line: print(line, file=sys.stderr, flush=True))
    shown = ", ".join(str(p) for p in written[:3]) + (" ..." if len(written) > 3 else "")
    print(f"rendered {len(written)} images in {time.perf_counter() - start:.1f} s: {shown}")
    return 0


__all__ = [
    "RenderArgumentError",
    "RenderJob",
    "StructureSpec",
    "add_render_parser",
    "jobs_from_args",
    "parse_structure_spec",
    "run_render",
]

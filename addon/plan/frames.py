"""A batch's images as plain data: frame ``i`` of a job as a still job, selections, sidecars.

Every image of every job of a batch has a number, 0-based, in job order (a still counts one,
an animated job its :func:`.animation.frame_count`): ``--frames A-B`` and ``--shard K/N``
select by these numbers. :func:`frame_of` turns a job and a frame number into a
:class:`Frame`, a still job holding everything the image depends on, so that any process (a
worker, a Dask task, a SLURM array task) renders that image identically.

Beside each image a small JSON sidecar (``NAME.png.json``) records the job's frame and a hash
of the frame's settings (:func:`settings_hash`); a rerun skips an image whose sidecar matches
(:func:`is_done`), so an interrupted movie resumes; stills are rendered anew every time
(``--rerender`` renders animation frames anew too). No bpy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...convert import __version__
from ...convert.errors import ArgumentError, OutputError
from .animation import ANIMATION_KEYS, frame_count, interpolate, is_animated, structure_values
from .jobs import RenderJob, StructureSpec, image_paths
from .series import time_point_of

__all__ = [
    "Frame",
    "batch_frames",
    "file_identity",
    "frame_of",
    "is_done",
    "parse_frame_range",
    "parse_shard",
    "select_frames",
    "settings_hash",
    "sidecar_path",
    "write_sidecar",
]


@dataclass(frozen=True)
class Frame:
    """One image of a batch: its number in the batch, the job's number and frame, the still
    job that renders it and, for a turntable, the orbit angle (degrees) about its axis
    (``job.turntable_axis``)."""

    index: int
    job_index: int
    frame: int
    job: RenderJob
    orbit_deg: float | None = None
    save_blend: Path | None = None  # the job's scene, saved after its last frame
    animated: bool = False  # a frame of an animation: sidecar written, skipped when done
    #: A still of a TOML batch: sidecar written and skipped when done, as a frame is.
    resumable: bool = False

    @property
    def path(self) -> Path:
        """The image file."""
        return self.job.output


_STILL = {name: () for name in ANIMATION_KEYS}


def frame_of(job: RenderJob, frame: int, index: int = 0, job_index: int = 0) -> Frame:
    """Frame ``frame`` of ``job`` as a still job: a pure function of the two."""
    n = frame_count(job)
    if not 0 <= frame < n:
        raise ArgumentError(f"frame {frame} is not a frame of the job (0..{n - 1})")
    path = image_paths(job)[frame]
    changes: dict[str, Any] = {
        "output": path, "frames": 0, "turntable": 0, "movie": None, "fps": None,
        "save_blend": None, **_STILL,
    }  # fmt: skip
    if job.camera_path:
        keys = job.camera_path
        at = [k.frame for k in keys]
        value = interpolate(
            at, [[*k.position, *k.focal_point, *k.view_up, k.view_angle] for k in keys], frame
        )
        changes.update(
            camera_position=tuple(value[0:3].tolist()),
            camera_focal_point=tuple(value[3:6].tolist()),
            camera_view_up=tuple(value[6:9].tolist()),
            camera_view_angle=float(value[9]),
        )
    if job.clip_plane_path:
        plane = _interpolated(job.clip_plane_path, frame)
        changes["clip_planes"] = [*job.clip_planes, plane]
    if job.clip_box_path:
        changes["clip_box"] = _interpolated(job.clip_box_path, frame)
    if job.structure_keys:
        extra = [
            StructureSpec(selector, alpha=alpha, visible=visible)
            for selector, alpha, visible in structure_values(job.structure_keys, frame)
        ]
        changes["structures"] = [*job.structures, *extra]
    if job.series_length:
        changes["time"] = time_point_of(job, frame)
        changes["frames_per_time_point"] = None
    orbit = 360.0 * frame / job.turntable if job.turntable else None
    last = frame == n - 1
    return Frame(
        index, job_index, frame, dataclasses.replace(job, **changes), orbit,
        job.save_blend if last else None, is_animated(job),
    )  # fmt: skip


def _interpolated(keys: Sequence[Any], frame: int) -> tuple[float, ...]:
    value = interpolate([k.frame for k in keys], [k.values for k in keys], frame)
    return tuple(float(x) for x in value)


def batch_frames(jobs: Sequence[RenderJob]) -> list[Frame]:
    """Every image of the batch, numbered in job order."""
    out: list[Frame] = []
    for j, job in enumerate(jobs):
        for n in range(frame_count(job) if is_animated(job) else 1):
            out.append(frame_of(job, n, index=len(out), job_index=j))
    return out


# ---------------------------------------------------------------------------- selections


def parse_frame_range(text: str) -> tuple[int, int]:
    """``A-B`` (or ``A``) as the inclusive range (A, B) of image numbers, 0-based."""
    from ...convert.ranges import parse_range

    bounds = parse_range(text)
    if bounds is None:
        raise ArgumentError(f"--frames {text!r}: expected A-B (image numbers from 0), e.g. 0-23")
    a, b = bounds
    if b < a:
        raise ArgumentError(f"--frames {text!r}: the last image comes before the first")
    return a, b


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` (K from 1 to N) as (K, N)."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if m is None or not 1 <= int(m[1]) <= int(m[2]):
        raise ArgumentError(f"--shard {text!r}: expected K/N with 1 <= K <= N, e.g. 1/4")
    return int(m[1]), int(m[2])


def select_frames(
    total: int, frames: tuple[int, int] | None = None, shard: tuple[int, int] | None = None
) -> list[int]:
    """The image numbers of ``total`` that ``--frames`` and then ``--shard`` select.

    Shard K of N is the K-th of N contiguous runs of nearly equal length (of the images
    ``--frames`` selected): the N shards are disjoint and together cover them all.
    """
    numbers = list(range(total))
    if frames is not None:
        a, b = frames
        if a >= total:
            raise ArgumentError(f"--frames {a}-{b}: the batch has images 0..{total - 1} only")
        numbers = numbers[a : b + 1]
    if shard is not None:
        k, n = shard
        m = len(numbers)
        numbers = numbers[(k - 1) * m // n : k * m // n]
    return numbers


# ---------------------------------------------------------------------------- sidecars


def sidecar_path(image: Path) -> Path:
    """The sidecar beside an image: ``NAME.png`` -> ``NAME.png.json``."""
    return image.with_name(image.name + ".json")


def file_identity(path: Path | None) -> Any:
    """What stands for a file's content in the hash: its size and modification time (the
    manifest's, for a converted folder)."""
    if path is None:
        return None
    target = path / "atlas.json" if path.is_dir() else path
    try:
        st = target.stat()
    except OSError:
        return str(path)
    return [str(path), st.st_size, st.st_mtime_ns]


@functools.cache
def _bpy_version() -> str | None:
    """The installed bpy wheel's version (without importing bpy), or None inside Blender."""
    try:
        return importlib.metadata.version("bpy")
    except importlib.metadata.PackageNotFoundError:
        return None


def settings_hash(frame: Frame) -> str:
    """A hash of everything the frame's image depends on: the still job (but where it is
    written), the orbit angle, the source and colour table files, this version and bpy's."""
    values = dataclasses.asdict(frame.job)
    for name in ("output", "save_blend", "movie"):
        values.pop(name, None)
    data = {
        "job": values,
        "orbit": frame.orbit_deg,
        "source": file_identity(frame.job.source),
        "colors": file_identity(frame.job.colors),
        "version": __version__,
        "bpy": _bpy_version(),
    }
    data_files = [*frame.job.points, *frame.job.neurons]
    if data_files:  # points and neurons (issue 20): their files' content too
        data["data_files"] = [file_identity(p) for p in data_files]
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def write_sidecar(frame: Frame) -> Path | None:
    """Record beside the rendered image of an animation's frame (or a still of a TOML batch)
    which frame it is and its settings hash (a still of the command line gets no sidecar: it
    is rendered anew every time)."""
    if not (frame.animated or frame.resumable):
        return None
    path = sidecar_path(frame.path)
    record = {"frame": frame.frame, "settings": settings_hash(frame), "version": __version__}
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_text(json.dumps(record) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def is_done(frame: Frame) -> bool:
    """Whether the animation frame's (or a TOML batch's still's) image exists with a sidecar
    of the same frame and settings (and the job's saved scene, for its last frame); never for
    a still of the command line."""
    if not (frame.animated or frame.resumable) or not frame.path.is_file():
        return False
    if frame.save_blend is not None and not frame.save_blend.is_file():
        return False
    try:
        record = json.loads(sidecar_path(frame.path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (
        isinstance(record, dict)
        and record.get("frame") == frame.frame
        and record.get("settings") == settings_hash(frame)
    )

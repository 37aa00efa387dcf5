"""H.264 MP4 movies of rendered frames, through PyAV (the ``av`` package: FFmpeg's libraries
in a wheel, so no ``ffmpeg`` program is needed). No bpy.

:func:`movies_of` groups a batch's frames by the movie their jobs name (jobs naming the same
file add their frames to it in job order); :func:`write_movie` encodes the PNG frames as
yuv420p H.264 at a chosen frame rate, atomically (a transparent film over black: H.264 keeps
no alpha). The PNG frames stay where they are. A small sidecar (``OUT.mp4.json``) records the
frames' settings hashes, so a rerun that rendered nothing new leaves the movie alone.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

import numpy as np

from ...convert.errors import ArgumentError
from ..plan.frames import Frame, is_done, settings_hash, sidecar_path
from ..plan.jobs import RenderJob

__all__ = ["DEFAULT_FPS", "Movie", "check_movies", "movies_of", "ready", "write_movie"]

#: Frames per second of a movie whose jobs give no ``fps``.
DEFAULT_FPS = 24.0


class Movie:
    """A movie file, its frame rate and the frames it shows, in order."""

    def __init__(self, path: Path, fps: float, frames: list[Frame]) -> None:
        self.path = path
        self.fps = fps
        self.frames = frames

    @property
    def rate(self) -> Fraction:
        """The frame rate as FFmpeg takes it (29.97 -> 2997/100)."""
        return Fraction(self.fps).limit_denominator(1001)

    def hash(self) -> str:
        """The frames' settings hashes and the rate, as recorded beside the movie."""
        return json.dumps([str(self.rate), [settings_hash(f) for f in self.frames]])

    def ready(self) -> bool:
        """Whether every frame of the movie is rendered."""
        return all(ready(f) for f in self.frames)

    def is_current(self) -> bool:
        """Whether the movie exists and was made from these very frames."""
        try:
            recorded = sidecar_path(self.path).read_text(encoding="utf-8")
        except OSError:
            return False
        return self.path.is_file() and recorded.strip() == self.hash()


def ready(frame: Frame) -> bool:
    """Whether the frame's image is there: rendered with its settings (an animation's frame)
    or at all (a still, which keeps no sidecar)."""
    return is_done(frame) if frame.animated else frame.path.is_file()


def movies_of(jobs: Sequence[RenderJob], frames: Sequence[Frame]) -> list[Movie]:
    """The movies the batch's jobs name, each with its frames (every frame of the batch
    whose job names it, in batch order) and frame rate."""
    movies: dict[Path, Movie] = {}
    for f in frames:
        job = jobs[f.job_index]
        if job.movie is None:
            continue
        movie = movies.setdefault(job.movie, Movie(job.movie, job.fps or DEFAULT_FPS, []))
        movie.frames.append(f)
    return list(movies.values())


def check_movies(jobs: Sequence[RenderJob], movies: Sequence[Movie]) -> None:
    """Refuse a movie whose jobs disagree on size or frame rate, or when PyAV is missing."""
    for movie in movies:
        named = [j for j in jobs if j.movie == movie.path]
        if len({j.size for j in named}) > 1:
            raise ArgumentError(f"movie {movie.path}: its jobs render different sizes")
        if len({j.fps or DEFAULT_FPS for j in named}) > 1:
            raise ArgumentError(f"movie {movie.path}: its jobs give different fps")
        if any(f.path.suffix.lower() != ".png" for f in movie.frames):
            raise ArgumentError(f"movie {movie.path}: its frames must be .png images")
    if movies:
        try:
            import av  # noqa: F401
        except ImportError:
            raise ArgumentError(
                "--movie needs PyAV: pip install av (or label-volumes[farm])"
            ) from None


def _over_black(image: np.ndarray) -> np.ndarray:
    """RGB in 8-bit levels; a transparent film's pixels over black (H.264 keeps no alpha)."""
    from ..image.png import to_levels

    rgb = to_levels(image)
    if image.shape[-1] == 4:
        rgb = rgb * (to_levels(image[..., 3:].repeat(3, -1)) / 255.0)
    return rgb


def write_movie(movie: Movie, crf: int = 18) -> Path:
    """Encode the movie's PNG frames as H.264 (yuv420p, constant quality ``crf``) and record
    their hashes beside it; the file appears only once complete."""
    import av

    from ..image.png import read_png

    movie.path.parent.mkdir(parents=True, exist_ok=True)
    tmp = movie.path.with_name(f".{movie.path.stem}.partial{movie.path.suffix}")
    with av.open(str(tmp), mode="w", format="mp4") as container:
        stream = None
        for f in movie.frames:
            rgb = np.clip(np.rint(_over_black(read_png(f.path))), 0, 255).astype(np.uint8)
            if stream is None:
                stream = container.add_stream("libx264", rate=movie.rate)
                codec = stream.codec_context  # PyAV 19 deprecates these on the stream itself
                codec.height, codec.width = rgb.shape[:2]
                codec.pix_fmt = "yuv420p"
                codec.options = {"crf": str(crf)}
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            container.mux(stream.encode(frame))
        if stream is not None:
            container.mux(stream.encode())
    os.replace(tmp, movie.path)
    sidecar_path(movie.path).write_text(movie.hash() + "\n", encoding="utf-8")
    return movie.path

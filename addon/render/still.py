"""Render a still to a file safely: atomically, in the format its extension names, with the
denoiser's corrupted corners rendered beyond the image and cut off, the same bytes for the same
render.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ...convert.errors import RenderError
from ...convert.progress import Progress, no_progress
from ..image.metadata import drop_volatile_metadata
from ..plan.output_paths import ImageFormat, image_format

__all__ = ["OVERSCAN_PX", "cycles_progress", "parse_render_stats", "render_still"]


#: Pixels rendered beyond each edge of a denoised image and cut off afterwards:
#: OpenImageDenoise corrupts the 2-3 pixels at each image corner (measured: up to 26/255 on a
#: flat background, at every size from 64 to 256 px, whatever its quality or prefilter).
OVERSCAN_PX = 4


def render_still(
    scene: Any,
    path: str | os.PathLike[str],
    *,
    overscan: int | None = None,
    progress: Progress = no_progress,
    finish: Callable[[Path], None] | None = None,
) -> Path:
    """Render ``scene``'s current frame to ``path`` and return the path.

    The file format is the one the extension names (:data:`..plan.output_paths.IMAGE_FORMATS`:
    PNG, JPEG, OpenEXR, TIFF; another extension raises :class:`ArgumentError`); the scene's
    own image settings are used where they already are of that format, and restored after.
    The path is taken literally: braces are not Blender 5's path templates.

    The image is rendered to a hidden temporary file in the destination folder, renamed into
    place once it is complete, so a failed render never leaves a half-written or
    stale-looking file; an existing file at ``path`` is replaced only on success. Raises
    :class:`RenderError` when the folder does not exist or is not writable, when the scene has
    no camera, or when Blender writes nothing. This is the one function in the add-on's
    library code that uses bpy.ops.

    ``overscan`` pixels (default :data:`OVERSCAN_PX` when denoising, else 0) are rendered
    around the image with the same camera geometry and cut off before the file is placed.
    The same render gives the same bytes: a PNG is written again without metadata, and the
    render times Cycles stamps into EXR and JPEG files and the date OpenImageIO puts into TIFFs
    are taken out (:func:`..image.metadata.drop_volatile_metadata`); the scene's own
    stamps are left out by :func:`.settings.configure_render`.
    ``finish(temporary)`` (the figure's overlays) may change the picture before it is
    checked again and put in place.
    ``progress`` is told Cycles' samples as they are taken, with the time left when Cycles
    knows it (see :func:`cycles_progress`).
    """
    dest = Path(path).expanduser().resolve()
    fmt = image_format(dest)
    if overscan is None:
        overscan = OVERSCAN_PX if scene.cycles.use_denoising else 0
    folder = dest.parent
    if folder.exists() and not folder.is_dir():
        raise RenderError(f"cannot render to {dest}: {folder} is a file, not a folder")
    if not folder.is_dir():
        raise RenderError(f"cannot render to {dest}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RenderError(f"cannot render to {dest}: folder {folder} is not writable")
    if scene.camera is None:
        raise RenderError("cannot render: the scene has no camera (scene.camera is None)")
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{dest.stem}.", suffix=f".partial{dest.suffix}", dir=folder
        )
    except OSError as exc:
        raise RenderError(f"cannot render to {dest}: {exc}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    render = scene.render
    old = (render.filepath, render.use_file_extension)
    try:
        tmp.unlink()  # Blender must create the file itself: its existence then means success
        render.filepath = _literal(str(tmp))
        render.use_file_extension = False
        with _image_settings(scene, fmt), _overscanned(scene, overscan), cycles_progress(progress):
            result = _render_operator(scene)
        if "FINISHED" not in result or not tmp.is_file() or tmp.stat().st_size == 0:
            raise RenderError(f"Blender wrote no image for {dest} (render returned {result})")
        _finish_file(tmp, dest, fmt, overscan, finish)
        os.replace(tmp, dest)
    except RenderError:
        raise
    except (RuntimeError, OSError) as exc:
        saving = _SAVE_ERROR.search(str(exc))  # Blender's own: "... (File too large) cannot save"
        if saving:
            raise RenderError(f"cannot write {dest}: {saving[1]}") from exc
        raise RenderError(f"rendering {dest} failed: {exc}") from exc
    finally:
        render.filepath, render.use_file_extension = old
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return dest


def _finish_file(
    tmp: Path, dest: Path, fmt: ImageFormat, overscan: int, finish: Callable[[Path], None] | None
) -> None:
    """Make the rendered temporary the file to put in place: checked whole, the overscan cut
    off (a PNG always rewritten, without metadata), ``finish`` applied, volatile metadata
    taken out, and checked again where it was rewritten."""
    _check_complete(tmp, dest, fmt)
    rewritten = bool(overscan) or fmt.file_format == "PNG"
    if rewritten:
        _crop(tmp, overscan, fmt)
    if finish is not None:  # the figure's overlays, drawn into the finished picture
        finish(tmp)
        rewritten = True
    if drop_volatile_metadata(tmp, fmt.file_format) or rewritten:
        _check_complete(tmp, dest, fmt)


def _check_complete(tmp: Path, dest: Path, fmt: ImageFormat) -> None:
    """Raise RenderError where the image file written is not whole (a full disk or a file size
    limit cuts a write short, and neither Blender nor VTK's writer says so): a PNG's chunks
    and CRCs up to IEND, a JPEG's end marker, an EXR or TIFF that Blender reads back."""
    if fmt.file_format == "PNG":
        from ..image.png import png_complete

        whole = png_complete(tmp)
    elif fmt.file_format == "JPEG":
        whole = tmp.read_bytes().rstrip(b"\0")[-2:] == b"\xff\xd9"
    else:
        whole = _loads(tmp)
    if not whole:
        free = shutil.disk_usage(tmp.parent).free
        raise RenderError(
            f"cannot write {dest}: the image came out incomplete ({tmp.stat().st_size} bytes "
            f"written, {free} bytes free on its disk: full, or over a file size limit)"
        )


def _loads(path: Path) -> bool:
    """Whether Blender reads the image file back (an EXR or TIFF cut short it does not)."""
    import imbuf

    try:
        image = imbuf.load(str(path))
    except (OSError, ValueError):
        return False
    image.free()
    return True


def _literal(path: str) -> str:
    """``path`` escaped for Blender 5's path templates: ``{`` and ``}`` are doubled."""
    return path.replace("{", "{{").replace("}", "}}")


@contextlib.contextmanager
def _image_settings(scene: Any, fmt: ImageFormat):
    """Write ``fmt`` for the duration; the scene's settings stay where they are of that format."""
    img = scene.render.image_settings
    if img.file_format == fmt.file_format:
        yield
        return
    saved = (img.file_format, img.color_mode, img.color_depth)
    try:
        img.file_format = fmt.file_format
        img.color_mode = "RGBA" if fmt.alpha and scene.render.film_transparent else "RGB"
        img.color_depth = fmt.color_depth
        yield
    finally:
        img.file_format = saved[0]
        img.color_mode, img.color_depth = saved[1:]


@contextlib.contextmanager
def _overscanned(scene: Any, margin: int):
    """Enlarge the image by ``margin`` pixels on every side, keeping every pixel where it was:
    the sensor (or orthographic scale) along the fitted axis grows with the pixel count."""
    if margin <= 0:
        yield
        return
    render, cam = scene.render, scene.camera.data
    width, height = render.resolution_x, render.resolution_y
    fit = cam.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width >= height else "VERTICAL"
    pixels = width if fit == "HORIZONTAL" else height
    k = (pixels + 2 * margin) / pixels
    sensor = "sensor_width" if fit == "HORIZONTAL" or cam.sensor_fit == "AUTO" else "sensor_height"
    saved = (getattr(cam, sensor), cam.ortho_scale, cam.shift_x, cam.shift_y, width, height)
    try:
        setattr(cam, sensor, saved[0] * k)
        cam.ortho_scale = saved[1] * k
        cam.shift_x, cam.shift_y = saved[2] / k, saved[3] / k
        render.resolution_x, render.resolution_y = width + 2 * margin, height + 2 * margin
        yield
    finally:
        setattr(cam, sensor, saved[0])
        cam.ortho_scale, cam.shift_x, cam.shift_y = saved[1:4]
        render.resolution_x, render.resolution_y = width, height


def _crop(path: Path, margin: int, fmt: ImageFormat) -> None:
    """Cut ``margin`` pixels (0: none) off every side of the image file, in its own format
    (PNG bit for bit through :mod:`.png`, which writes no metadata: the same render gives the
    same bytes; the others through Blender's image buffers)."""
    if fmt.file_format == "PNG":
        from ..image.png import read_png, write_png

        try:
            image = read_png(path)
        except OSError as exc:
            raise RenderError(f"cannot read back the rendered image: {exc}") from exc
        h, w = image.shape[:2]
        write_png(path, image[margin : h - margin, margin : w - margin])
        return
    import imbuf

    image = imbuf.load(str(path))
    try:
        w, h = image.size
        image.crop((margin, margin), (w - margin - 1, h - margin - 1))
        imbuf.write(image, filepath=str(path))
    finally:
        image.free()


def _render_operator(scene: Any) -> set[str]:
    """Blender's render operator, writing the still to ``scene.render.filepath``.

    Blender prints an operator's reports through Python's ``sys.stdout``, which the command
    line's :func:`.blender_output.hidden_output` keeps pointing at the terminal for its own
    lines: during the call they go to the process's file descriptor 1 instead, where Blender's
    other output goes (hidden there, shown with ``--verbose``)."""
    import bpy

    own = sys.__stdout__ or sys.stdout
    try:
        with contextlib.redirect_stdout(own):
            return bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        with contextlib.suppress(OSError, ValueError):
            own.flush()


_SAVE_ERROR = re.compile(r"\(([^()]*)\) cannot save")
_SAMPLE = re.compile(r"\bSample (\d+)/(\d+)")
_REMAINING = re.compile(r"\bRemaining: ([\d:.]+)")


def parse_render_stats(stats: str) -> tuple[int, int, str] | None:
    """(samples done, samples in all, what) from one of Cycles' status lines
    (``Remaining: 00:03.12 | Mem: 3M | Sample 4/16``), or None for a line without samples."""
    sample = _SAMPLE.search(stats)
    if sample is None:
        return None
    remaining = _REMAINING.search(stats)
    what = f"{remaining[1]} left" if remaining else ""
    return int(sample[1]), int(sample[2]), what


@contextlib.contextmanager
def cycles_progress(progress: Progress) -> Iterator[None]:
    """Within the block, tell ``progress`` Cycles' samples from its status lines (Blender's
    ``render_stats`` handler); nothing at all where ``progress`` is the silent one."""
    if progress is no_progress:
        yield
        return
    import bpy

    def on_stats(stats: Any, *_: Any) -> None:
        parsed = parse_render_stats(str(stats))
        if parsed is not None:
            progress(*parsed)

    bpy.app.handlers.render_stats.append(on_stats)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            bpy.app.handlers.render_stats.remove(on_stats)

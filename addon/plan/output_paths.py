"""Where renders and scenes go: image formats by extension, writable folders, frame names.

Plain Python (no bpy): the command line checks every output with these before it renders
anything, and :func:`..render.still.render_still` picks the file format with
:func:`image_format`, for the command line and the add-on's *Render* alike.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ...convert.errors import ArgumentError

__all__ = [
    "IMAGE_FORMATS",
    "ImageFormat",
    "check_frame_name",
    "check_writable",
    "frame_path",
    "image_format",
    "image_suffixes",
]


@dataclass(frozen=True)
class ImageFormat:
    """How Blender writes one kind of image file."""

    file_format: str  # scene.render.image_settings.file_format
    color_depth: str  # image_settings.color_depth
    alpha: bool  # whether the format keeps a transparent film's alpha
    name: str  # for messages


_PNG = ImageFormat("PNG", "8", True, "PNG")
_JPEG = ImageFormat("JPEG", "8", False, "JPEG")
_EXR = ImageFormat("OPEN_EXR", "32", True, "OpenEXR (32-bit float, scene-linear)")
_TIFF = ImageFormat("TIFF", "8", True, "TIFF")

#: Image formats by file extension (lower case): the one table of what a render can write.
IMAGE_FORMATS: dict[str, ImageFormat] = {
    ".png": _PNG,
    ".jpg": _JPEG,
    ".jpeg": _JPEG,
    ".exr": _EXR,
    ".tif": _TIFF,
    ".tiff": _TIFF,
}


def image_suffixes() -> str:
    """The extensions a render can write, for messages: ``.png, .jpg, ...``."""
    return ", ".join(IMAGE_FORMATS)


def image_format(path: str | os.PathLike[str]) -> ImageFormat:
    """The format an image file's extension names; ArgumentError for any other extension."""
    suffix = Path(path).suffix.lower()
    found = IMAGE_FORMATS.get(suffix)
    if found is None and Path(path).is_dir():
        raise ArgumentError(f"{path} is a folder: name the image file, e.g. {Path(path) / 'x.png'}")
    if found is None:
        named = f"extension {suffix!r}" if suffix else "no extension"
        raise ArgumentError(
            f"cannot write the image {path}: {named}; use one of {image_suffixes()}"
        )
    return found


def check_writable(path: str | os.PathLike[str], what: str) -> None:
    """Raise ArgumentError unless the file ``path`` can be created (folders made as needed).

    Checks that ``path`` is not a folder and that its nearest existing ancestor is a folder
    (not a file) in which this process can create a file (tried with an empty temporary file,
    removed at once: permissions alone do not tell, e.g. for root on /proc).
    """
    path = Path(path).expanduser().absolute()
    if path.is_dir():
        raise ArgumentError(f"cannot write the {what} {path}: it is a folder")
    parent = path.parent
    while not parent.exists():
        if parent.is_symlink():  # a dangling link: mkdir would fail on it
            raise ArgumentError(f"cannot write the {what} {path}: {parent} is a broken link")
        parent = parent.parent
    if not parent.is_dir():
        raise ArgumentError(f"cannot write the {what} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK) or not _can_create_in(parent):
        raise ArgumentError(f"cannot write the {what} {path}: folder {parent} is not writable")


def _can_create_in(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (root passes os.access even on /proc)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".label-volumes-check.", dir=folder)
    except OSError:
        return False
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return True


def check_frame_name(output: Path) -> None:
    """Raise ArgumentError where a turntable name's braces are not ``{frame}`` placeholders."""
    if "{" not in output.name and "}" not in output.name:
        return
    try:
        output.name.format(frame=0)
    except (KeyError, IndexError, ValueError) as exc:
        raise ArgumentError(
            f"turntable output {output.name!r}: only {{frame}} (or e.g. {{frame:03d}}) may "
            f"stand in braces; write {{{{ and }}}} for literal braces ({exc})"
        ) from None


def frame_path(output: Path, n: int) -> Path:
    """The file of turntable frame n: ``{frame}`` in the name, or ``_NNN`` before the suffix.

    With ``{frame}`` the name is a Python format string (``{{`` and ``}}`` are literal braces);
    without it the name is used literally.
    """
    if "{frame" in output.name:
        return output.with_name(output.name.format(frame=n))
    return output.with_name(f"{output.stem}_{n:03d}{output.suffix}")

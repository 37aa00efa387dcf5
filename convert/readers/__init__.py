"""Read 3D label fields into a :class:`LabelField`: one module per format, one table of formats.

:data:`FORMATS` is the single list of what the converter reads. The suffixes
(:data:`SUFFIXES`), the file browser's filter (:func:`file_browser_glob`), the command line's
help (:func:`formats_help`) and a file's name without its extension (:func:`stem`) all derive
from it; to add a format, write its module and add one :class:`Format` here.

The geometry (origin, spacing, direction) is always parsed from the file header by our own
code, once per file, because VTK 9.7's readers drop or misread direction matrices (each format
module says how). VTK reads the voxels of MetaImage and VTK XML files only, and is imported by
:mod:`.vtk_io` alone, lazily: importing this package does not load VTK.

World coordinates are the file's own physical coordinates in mm (NIfTI units are converted to
mm); no LPS/RAS conversion is made: ``LabelField.space`` says which one the file uses.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..labelfield import LabelField
from ._common import Raw, as_labels, geometry
from .metaimage import read_metaimage
from .mgh import read_mgh
from .nifti import read_nifti
from .nrrd import read_nrrd
from .vti import read_vti

__all__ = [
    "FORMATS",
    "SUFFIXES",
    "Format",
    "file_browser_glob",
    "format_of",
    "formats_help",
    "read_label_field",
    "stem",
]


@dataclass(frozen=True)
class Format:
    """One file format the converter reads."""

    name: str
    #: File name endings, lower case, matched case-insensitively; double extensions included.
    suffixes: tuple[str, ...]
    #: Reads a file of this format into voxels and geometry (validated by the caller).
    reader: Callable[[Path], Raw]
    #: One line for help texts.
    description: str


FORMATS: tuple[Format, ...] = (
    Format(
        "MetaImage",
        (".mha", ".mhd"),
        read_metaimage,
        "ITK's format: attached or detached data, raw or compressed",
    ),
    Format(
        "NRRD",
        (".nrrd", ".seg.nrrd"),
        read_nrrd,
        "raw, gzip, bzip2 or ascii; 3D Slicer segment names and colours",
    ),
    Format(
        "NIfTI",
        (".nii", ".nii.gz"),
        read_nifti,
        "NIfTI-1 and NIfTI-2 single files: sform, else qform",
    ),
    Format(
        "FreeSurfer MGH",
        (".mgz", ".mgh"),
        read_mgh,
        "FreeSurfer volumes (aseg.mgz, aparc+aseg.mgz): gzip or plain",
    ),
    Format("VTK image data", (".vti",), read_vti, "VTK XML image data"),
)

#: File name endings the readers accept (matched case-insensitively), in table order.
SUFFIXES: tuple[str, ...] = tuple(s for f in FORMATS for s in f.suffixes)


def format_of(path: str | Path) -> Format | None:
    """The format a file name says (by its longest matching suffix), or None."""
    name = Path(path).name.lower()
    matches = [(len(s), f) for f in FORMATS for s in f.suffixes if name.endswith(s)]
    return max(matches, key=lambda m: m[0])[1] if matches else None


def stem(path: str | Path) -> str:
    """A file's name without its label-field extension (``brain.nii.gz`` -> ``brain``).

    Names with no known suffix lose their last extension, as :attr:`Path.stem`.
    """
    path = Path(path)
    name = path.name
    lowered = name.lower()
    known = [s for s in SUFFIXES if lowered.endswith(s) and len(s) < len(name)]
    if known:
        return name[: -max(len(s) for s in known)]
    return path.stem


def file_browser_glob() -> str:
    """A file-browser filter (``*.mha;*.mhd;...``): suffixes not already covered by another."""
    kept = [s for s in SUFFIXES if not any(s != t and s.endswith(t) for t in SUFFIXES)]
    return ";".join(f"*{s}" for s in kept)


def formats_help() -> str:
    """One line per format for help texts: name, suffixes and description."""
    return "\n".join(f"  {f.name} ({' '.join(f.suffixes)}): {f.description}" for f in FORMATS)


#: Files that mark a BrainGlobe atlas folder (brainglobe-atlasapi's layout).
BRAINGLOBE_FILES = ("annotation.tiff", "structures.json")


def folder_message(path: Path) -> str:
    """The one line saying that ``path`` is a folder where a label field file was expected,
    and what to do with it: a converted atlas, a BrainGlobe atlas, a folder of label fields."""
    from ..manifest import is_atlas_folder

    if is_atlas_folder(path):
        return (
            f"{path} is a folder already converted (it holds atlas.json): render it with "
            f"'label-volumes render {path}', or use Load Atlas in Blender"
        )
    if all((path / name).is_file() for name in BRAINGLOBE_FILES):
        return (
            f"{path} looks like a BrainGlobe atlas folder, whose annotation.tiff is not a format "
            "read here: save the annotation volume as NIfTI or NRRD with its voxel size "
            "(for example with brainglobe-atlasapi and nibabel) and convert that file"
        )
    fields = sorted(p.name for p in path.iterdir() if p.is_file() and format_of(p) is not None)
    if fields:
        shown = ", ".join(fields[:3]) + (", ..." if len(fields) > 3 else "")
        return f"{path} is a folder, not a label field: give one of its files ({shown})"
    return f"{path} is a folder, not a label field file ({', '.join(SUFFIXES)})"


def read_label_field(path: str | Path) -> LabelField:
    """Read a 3D integer label field and its index-to-world geometry from ``path``.

    The format is chosen by the file name's suffix (see :data:`FORMATS`). Float files are
    accepted when every value is an integer and are cast to the smallest integer type that
    holds them.

    Raises:
        InputError: one line naming the file, when it is missing or a folder, of an unknown type,
            unreadable or truncated, not 3D, multi-component, non-integer, of a 64-bit type
            (or uint32 above 2**31 - 1), or when every voxel is background (0).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(folder_message(path))
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    fmt = format_of(path)
    if fmt is None:
        raise InputError(
            f"{path}: unknown label field type (expected one of {', '.join(SUFFIXES)})"
        )
    try:
        raw = fmt.reader(path)
    except InputError:
        raise
    except MemoryError:
        raise InputError(
            f"{path}: the volume its header describes does not fit in memory"
        ) from None
    except (OSError, EOFError, ValueError, IndexError, struct.error, zlib.error) as exc:
        raise InputError(f"{path}: cannot read the file ({exc})") from exc
    labels = as_labels(raw.data, path)
    spacing, origin, direction = geometry(raw.spacing, raw.origin, raw.direction, path)
    return LabelField(
        labels=labels,
        spacing=spacing,
        origin=origin,
        direction=direction,
        space=raw.space,
        source=path,
        segments=raw.segments,
    )

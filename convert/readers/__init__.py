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

Two formats are folders, recognised by what they hold (``Format.detect``): BrainGlobe atlases
(:mod:`.brainglobe`, RAS mm from their resolution and orientation) and OME-Zarr label images
(:mod:`.omezarr`, whose labels the converter reads chunk by chunk).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError, InputError
from ..grids.chunked import ChunkedLabels
from ..labelfield import LabelField
from ._common import READING, Peak, Raw, as_labels, check_run_fits, geometry
from .brainglobe import is_brainglobe, read_brainglobe
from .metaimage import read_metaimage
from .mgh import read_mgh
from .nifti import read_nifti
from .nrrd import read_nrrd
from .omezarr import is_omezarr, read_omezarr
from .vti import read_vti

__all__ = [
    "FORMATS",
    "READING",
    "SUFFIXES",
    "Format",
    "Peak",
    "check_run_fits",
    "field_of",
    "file_browser_glob",
    "format_of",
    "formats_help",
    "read_label_field",
    "reading",
    "stem",
]


@dataclass(frozen=True)
class Format:
    """One file format the converter reads."""

    name: str
    #: File name endings, lower case, matched case-insensitively; double extensions included.
    suffixes: tuple[str, ...]
    #: Reads a file of this format into voxels and geometry (validated by the caller); takes
    #: ``peak`` (the run's memory, checked against the header before reading the voxels).
    reader: Callable[..., Raw]
    #: One line for help texts.
    description: str
    #: For formats stored as folders (no suffix): whether a folder is one.
    detect: Callable[[Path], bool] | None = None
    #: Whether the format holds a pyramid (``--level``, ``--voxel-size`` choose a level).
    pyramid: bool = False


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
    Format(
        "BrainGlobe atlas",
        (),
        read_brainglobe,
        "classic (annotation.tiff, structures.json) or version 3 (manifest.json)",
        detect=is_brainglobe,
    ),
    Format(
        "OME-Zarr labels",
        (),
        read_omezarr,
        "image.ome.zarr/labels/NAME, NGFF 0.4 and 0.5, read chunk by chunk",
        detect=is_omezarr,
        pyramid=True,
    ),
)

#: File name endings the readers accept (matched case-insensitively), in table order.
SUFFIXES: tuple[str, ...] = tuple(s for f in FORMATS for s in f.suffixes)


def format_of(path: str | Path) -> Format | None:
    """The format a file name says (by its longest matching suffix), or a folder format that
    recognises the folder, or None."""
    if Path(path).is_dir():
        return next((f for f in FORMATS if f.detect is not None and f.detect(Path(path))), None)
    name = Path(path).name.lower()
    matches = [(len(s), f) for f in FORMATS for s in f.suffixes if name.endswith(s)]
    return max(matches, key=lambda m: m[0])[1] if matches else None


def stem(path: str | Path) -> str:
    """A file's name without its label-field extension (``brain.nii.gz`` -> ``brain``).

    Names with no known suffix lose their last extension, as :attr:`Path.stem`. A BrainGlobe
    version 3 folder (``atlases/allen_mouse_25um/1_0``) is named after its atlas as well:
    ``allen_mouse_25um_1_0``.
    """
    path = Path(path)
    name = path.name
    if path.is_dir() and (path / "manifest.json").is_file() and name.replace("_", "").isdigit():
        return f"{path.parent.name}_{name}"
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
    return "\n".join(
        f"  {f.name} ({' '.join(f.suffixes) or 'folder'}): {f.description}" for f in FORMATS
    )


def folder_message(path: Path) -> str:
    """The one line saying that ``path`` is a folder where a label field file was expected,
    and what to do with it: a converted atlas, a BrainGlobe atlas, a folder of label fields."""
    from ..manifest import is_atlas_folder

    if is_atlas_folder(path):
        return (
            f"{path} is a folder already converted (it holds atlas.json): render it with "
            f"'label-volumes render {path}', or use Load Atlas in Blender"
        )
    for labels, what in ((path / "labels", "an OME-Zarr image"), (path, "OME-Zarr labels")):
        names = sorted(p.name for p in labels.iterdir() if is_omezarr(p)) if labels.is_dir() else []
        if names:
            return f"{path} is {what}: give one of its label images ({', '.join(names)})"
    fields = sorted(p.name for p in path.iterdir() if p.is_file() and format_of(p) is not None)
    if fields:
        shown = ", ".join(fields[:3]) + (", ..." if len(fields) > 3 else "")
        return f"{path} is a folder, not a label field: give one of its files ({shown})"
    return f"{path} is a folder, not a label field file ({', '.join(SUFFIXES)})"


def read_label_field(
    path: str | Path,
    *,
    level: int | None = None,
    voxel_size: float | None = None,
    peak: Peak = READING,
    background_ok: bool = False,
) -> LabelField:
    """Read a 3D integer label field and its index-to-world geometry from ``path``.

    The format is chosen by the file name's suffix, or for folders by what they hold (see
    :data:`FORMATS`). Float files are accepted when every value is an integer and are cast to
    the smallest integer type that holds them. ``level`` or ``voxel_size`` (mm) choose the
    pyramid level of an OME-Zarr image (default: the finest that fits the memory budget,
    :func:`.omezarr.budget_bytes`); its labels are then read chunk by chunk by the converter.
    ``peak`` is the memory the run to follow takes (:class:`Peak`): a header claiming more
    voxels than the memory available holds for it is refused before its voxels are read.
    ``background_ok``: a field of background alone is accepted (a time point of a series).

    Raises:
        InputError: one line naming the file, when it is missing or a folder, of an unknown type,
            unreadable or truncated, not 3D, multi-component, non-integer, of a 64-bit type,
            or when every voxel is background (0), or when the run does not fit in memory.
    """
    path = Path(path)
    fmt = format_of(path)
    if path.is_dir() and fmt is None:
        raise InputError(folder_message(path))
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if fmt is None:
        raise InputError(
            f"{path}: unknown label field type (expected one of {', '.join(SUFFIXES)})"
        )
    pyramid = {"level": level, "voxel_size": voxel_size}
    if not fmt.pyramid and (level is not None or voxel_size is not None):
        raise ArgumentError(
            f"--level and --voxel-size choose an OME-Zarr pyramid level; {path} is {fmt.name}"
        )
    with reading(path):
        raw = fmt.reader(path, peak=peak, **(pyramid if fmt.pyramid else {}))
    return field_of(raw, path, background_ok=background_ok)


@contextmanager
def reading(path: Path) -> Iterator[None]:
    """Turn what reading ``path`` raises on a damaged or oversized file into one InputError
    line naming it (InputError itself passes through)."""
    try:
        yield
    except InputError:
        raise
    except MemoryError:
        raise InputError(
            f"{path}: the volume its header describes does not fit in memory"
        ) from None
    except (OSError, EOFError, ValueError, IndexError, ArithmeticError, struct.error,
            zlib.error) as exc:  # fmt: skip
        raise InputError(f"{path}: cannot read the file ({exc})") from exc
    except (KeyError, TypeError) as exc:  # metadata (JSON, TOML) of the wrong shape
        raise InputError(f"{path}: its metadata is damaged ({type(exc).__name__}: {exc})") from exc


def field_of(raw: Raw, path: Path, *, background_ok: bool = False) -> LabelField:
    """A reader's voxels and geometry, validated (:func:`._common.as_labels`,
    :func:`._common.geometry`), as the LabelField of ``path``."""
    labels = raw.data
    if not isinstance(labels, ChunkedLabels):
        labels = as_labels(labels, path, background_ok=background_ok)
    spacing, origin, direction = geometry(raw.spacing, raw.origin, raw.direction, path)
    return LabelField(
        labels=labels,
        spacing=spacing,
        origin=origin,
        direction=direction,
        space=raw.space,
        source=path,
        segments=raw.segments,
        notes=list(raw.notes),
        hemispheres=raw.hemispheres,
    )

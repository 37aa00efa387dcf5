"""The Python API of Label Volumes, for pipelines and notebooks: what the command line does.

``convert``, ``mesh`` and ``read_atlas`` need no Blender (importing this module does not import
bpy); ``load`` and ``render`` run Blender through the bpy module, imported when they are called.
The command line calls these functions (``label-volumes convert``, ``mesh``) or the same batch
code (``render``), so options, defaults, checks and messages are the same: bad arguments raise
:class:`ArgumentError`, unusable input :class:`InputError` (both :class:`LabelVolumesError`,
whose one-line message is what the command line prints)::

    from label_volumes import api

    manifest = api.convert("brain.mha", "brain_atlas", colors="colors.txt", smooth=0.8)
    api.render("brain_atlas", "brain.png", size=(400, 300), view="superior", say=print)
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .convert.errors import ArgumentError, InputError, LabelVolumesError
from .convert.grids.smoothing import DEFAULT_SMOOTH
from .convert.manifest import Manifest, is_atlas_folder, read_manifest
from .convert.mesh.extract import DEFAULT_MESH_SMOOTHING
from .convert.mesh.files import DEFAULT_FORMAT
from .convert.progress import Progress, Say, no_progress, say_nothing

if TYPE_CHECKING:
    from .addon.scene.atlas import Atlas
    from .convert.mesh.export import MeshResult

__all__ = [
    "ArgumentError",
    "InputError",
    "LabelVolumesError",
    "Manifest",
    "convert",
    "load",
    "mesh",
    "read_atlas",
    "render",
]

#: A file or folder name, as a string or a path.
PathLike = str | os.PathLike[str]
#: Labels to convert: ``"1,4,10-20"`` as ``--labels`` takes it, or the labels themselves.
Labels = str | Iterable[int]


def convert(
    source: PathLike | Sequence[PathLike],
    output: PathLike,
    *,
    colors: PathLike | None = None,
    smooth: float = DEFAULT_SMOOTH,
    labels: Labels | None = None,
    combined: bool = False,
    half: bool = False,
    level_set: bool = False,
    force: bool = False,
    treat_as_labels: bool = False,
    level: int | None = None,
    voxel_size: float | None = None,
    meshes: str | bool | None = None,
    mesh_smoothing: int = DEFAULT_MESH_SMOOTHING,
    decimate: float | None = None,
    time_step: float | None = None,
    say: Say | None = None,
    progress: Progress | None = None,
    summary: Say | None = None,
) -> Manifest:
    """Convert a label field into an atlas folder, as ``label-volumes convert`` does.

    ``source`` is a label field (a file, a BrainGlobe atlas or an OME-Zarr label image folder),
    ``output`` the folder to write (replaced only with ``force``; written atomically). The
    options are the command line's: ``smooth`` (sigma in voxels, 0 for hard edges), ``labels``
    (``"1,4,10-20"`` or a list of labels), ``combined`` (also ``atlas.vdb``), ``half`` (16-bit
    floats), ``level_set`` (each structure's narrow-band signed distance grid ``surface`` beside
    its density), ``treat_as_labels`` (convert a field that looks like an intensity image),
    ``level`` or ``voxel_size`` (an OME-Zarr pyramid level), ``meshes`` (a mesh format, or True
    for the default one) with ``mesh_smoothing`` and ``decimate``. A label field over time
    converts one time point at a time: a 4D NIfTI, an OME-Zarr image with a t axis, a glob
    pattern (``"seg_t*.nii.gz"``) or a list of its 3D files; ``time_step`` (seconds) overrides
    its own step (default: the file's, else 1 s).

    ``say`` hears the reader's notes and the warnings (``warning: ...``), one line a call;
    ``progress`` gets (done, total, structure) as grids are written; ``summary`` the closing
    line (``wrote 12 structures, ... in 0.4 s``). Returns the manifest written to
    ``output/atlas.json``. Raises ArgumentError for bad options, InputError (and the other
    :class:`LabelVolumesError` kinds) for unusable input or output.
    """
    from .convert.mesh.export import MeshOptions
    from .convert.pipeline import ConvertOptions
    from .convert.pipeline import convert as convert_field

    say = say or say_nothing
    options = ConvertOptions(
        colors=_optional_path(colors, "colors"),
        smooth=smooth,
        combined=combined,
        half=half,
        level_set=level_set,
        labels=_labels(labels),
        force=force,
        treat_as_labels=treat_as_labels,
        level=level,
        voxel_size=voxel_size,
        meshes=MeshOptions(DEFAULT_FORMAT if meshes is True else meshes, mesh_smoothing, decimate)
        if meshes
        else None,
        time_step=time_step,
    )
    result = convert_field(
        _source(source),
        _path(output, "output"),
        options,
        progress=progress or no_progress,
        warn=lambda message: say(f"warning: {message}"),
        info=say,
    )
    if summary is not None:
        summary(result.summary())
    return result.manifest


def mesh(
    source: PathLike,
    output: PathLike,
    *,
    colors: PathLike | None = None,
    labels: Labels | None = None,
    format: str = DEFAULT_FORMAT,
    mesh_smoothing: int = DEFAULT_MESH_SMOOTHING,
    decimate: float | None = None,
    force: bool = False,
    treat_as_labels: bool = False,
    level: int | None = None,
    voxel_size: float | None = None,
    say: Say | None = None,
) -> MeshResult:
    """Surface meshes of every structure of a label field, as ``label-volumes mesh`` makes them.

    ``output`` is a folder (one file per structure in ``format``: glb, ply, stl or obj) or a
    ``.glb`` file holding every structure; written atomically, replaced only with ``force``.
    ``mesh_smoothing`` is the windowed-sinc iterations (0: voxel steps), ``decimate`` the
    fraction of triangles to keep; ``labels``, ``treat_as_labels``, ``level`` and
    ``voxel_size`` as in :func:`convert` (any input :func:`convert` reads: OME-Zarr and
    BrainGlobe version 3 folders are read a slab of chunks at a time). ``say`` hears the
    reader's notes, the steps (``meshes: ...``) and warnings (``warning: ...``). Returns the
    result (``out``, ``structures``, ``triangles``, ``seconds``; ``summary()`` is the closing
    line). Raises ArgumentError for bad options, InputError for unusable input.
    """
    from .convert.mesh.export import MeshOptions, make_meshes

    say = say or say_nothing
    return make_meshes(
        _path(source, "source"),
        _path(output, "output"),
        colors=_optional_path(colors, "colors"),
        labels=_labels(labels),
        options=MeshOptions(format, mesh_smoothing, decimate),
        force=force,
        treat_as_labels=treat_as_labels,
        level=level,
        voxel_size=voxel_size,
        progress=lambda step: say(f"meshes: {step}"),
        warn=lambda message: say(f"warning: {message}"),
        info=say,
    )


def read_atlas(folder: PathLike) -> Manifest:
    """The manifest (``atlas.json``) of a converted atlas folder: its geometry, ``structures``
    (label, name, colour, file, voxel count, box) and ``groups``.

    Raises InputError where the folder is not a converted atlas or was converted by an older
    Label Volumes.
    """
    return read_manifest(_path(folder, "folder"))


def load(
    source: PathLike,
    *,
    colors: PathLike | None = None,
    smooth: float | None = None,
    name: str | None = None,
    scene: Any | None = None,
    opacity: float | None = None,
    unit_distance: float | None = None,
    shading: str | None = None,
) -> Atlas:
    """Build an atlas in the current Blender data (needs bpy): one Volume object per structure.

    ``source`` is a converted folder, or a label field (converted with ``colors`` and ``smooth``
    into the render cache first, once). ``scene`` defaults to the first scene, ``name`` to the
    folder's or file's name; ``opacity`` (per unit distance, 0..1), ``unit_distance`` (mm) and
    ``shading`` (emission or lit) default to the add-on's. Loading the same atlas again
    replaces it. Returns the :class:`~label_volumes.addon.scene.atlas.Atlas` (its collection,
    root empty, material and ``structures`` by label). Raises ArgumentError for bad options,
    InputError for unusable input.
    """
    from .addon.plan.looks import SHADING_MODES
    from .addon.plan.numbers import is_number

    path = _path(source, "source")
    if is_atlas_folder(path):
        for key, value in (("colors", colors), ("smooth", smooth)):
            if value is not None:
                raise ArgumentError(
                    f"load(): {key} applies to a label field; {path} is a converted folder, "
                    "whose grids were fixed when it was converted"
                )
    if opacity is not None and not (is_number(opacity) and 0.0 <= opacity <= 1.0):
        raise ArgumentError(f"load(): opacity must be in 0..1, got {opacity}")
    if unit_distance is not None and not (is_number(unit_distance) and unit_distance > 0):
        raise ArgumentError(f"load(): unit_distance must be > 0 mm, got {unit_distance}")
    if shading is not None and shading not in SHADING_MODES:
        raise ArgumentError(
            f"load(): shading must be one of {', '.join(SHADING_MODES)}, got {shading!r}"
        )
    given = {
        "smooth": smooth, "name": name, "scene": scene, "alpha": opacity,
        "unit_distance_mm": unit_distance, "shading": shading,
    }  # fmt: skip
    from .addon.scene.atlas import load as load_into_blender  # bpy

    return load_into_blender(
        path, _optional_path(colors, "colors"), **{k: v for k, v in given.items() if v is not None}
    )


#: Where render()'s messages say the bad value was given.
_WHERE = "render()"


def render(
    source: PathLike, output: PathLike, *, say: Say | None = None, **options: Any
) -> list[Path]:
    """Render an atlas with Cycles (needs bpy), as ``label-volumes render`` does.

    ``source`` is a converted folder or a label field (converted into the cache first),
    ``output`` the image (its extension names the format; ``{frame}`` in it for animations).
    ``options`` are those of a TOML ``[[render]]`` table, named as there (the command line's
    without ``--``, ``_`` for ``-``): ``colors``, ``size=(w, h)``, ``preset``, ``samples``,
    ``view``, ``camera_position``, ``opacity``, ``structure={"left_*": "0.05"}`` (or a list of
    ``"SELECTOR=SPEC"``), ``clip_plane``, ``clip_box``, ``background``, ``transparent``,
    ``turntable``, ``look``, ``save_blend``, ``movie`` ... Relative paths are taken from the
    current folder. Every value is checked before anything is loaded: ArgumentError (an
    unknown option, a value of the wrong kind or range) or InputError (a missing source or
    colour table), each with its one-line message.

    ``say`` hears the progress lines (``[1/1] rendering ...``) and the closing summary. Returns
    every image the job writes, in order (animation frames already rendered with the same
    settings are skipped, and listed too).
    """
    from .addon.plan.jobs import image_paths
    from .addon.plan.values import job_from_values

    say = say or say_nothing
    values = {"source": source, "output": output, **options}  # paths checked there too
    job = job_from_values(values, Path.cwd(), _WHERE)
    from .addon.render.batch import BatchOptions, run_batch  # the command line's batch

    say(run_batch([job], BatchOptions(fail_fast=True), say).summary)  # its error raises
    return image_paths(job)


def _path(value: PathLike, name: str) -> Path:
    """``value`` as a Path; ArgumentError for an empty or non-path value (an empty name would
    be read as the current folder)."""
    if not isinstance(value, str | os.PathLike) or not os.fspath(value):
        raise ArgumentError(f"{name} must be a file or folder name, got {value!r}")
    return Path(value)


def _source(value: PathLike | Sequence[PathLike]) -> Path | list[Path]:
    """A source as :func:`_path`, or the files of a series (one file alone: that file)."""
    if isinstance(value, str | os.PathLike):
        return _path(value, "source")
    if not isinstance(value, Sequence) or not value:
        raise ArgumentError(f"source must be a file or folder name, or files, got {value!r}")
    files = [_path(v, "source") for v in value]
    return files[0] if len(files) == 1 else files


def _optional_path(value: PathLike | None, name: str) -> Path | None:
    """:func:`_path`, where None (not given) stays None."""
    return None if value is None else _path(value, name)


def _labels(labels: Labels | None) -> set[int] | None:
    """The labels asked for, checked as ``--labels`` is (ArgumentError), or None for all."""
    from .convert.pipeline import parse_label_list

    if labels is None or isinstance(labels, str):
        return parse_label_list(labels) if labels is not None else None
    values = list(labels) if isinstance(labels, Iterable) else None
    if values is None or not all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        raise ArgumentError(f"labels must be text like 1,4,10-20 or whole numbers, got {labels!r}")
    return parse_label_list(",".join(str(v) for v in values))

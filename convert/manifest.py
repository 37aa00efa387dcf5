"""The output folder's contract: file names, the grid name and the JSON manifest (atlas.json).

Other tools (the add-on, Houdini, scripts) read converted folders through this schema alone:
```
OUT/atlas.json                          the manifest (this module)
OUT/structures/<label>_<safe_name>.vdb  one FloatGrid named GRID_NAME per structure (and
                                        with --level-set its level set, LEVEL_SET_NAME)
OUT/atlas.vdb                           optional: every structure as a grid named after it
```
A label field over time (:mod:`.series`) writes each structure's grids once per time point,
``OUT/structures/<label>_<safe_name>_<tttt>.vdb`` for t = 0000 .. T-1 (an empty grid of the
same name and transform where the structure has no voxels): Blender loads them as one volume
sequence. Its manifest records the times (``Manifest.time_points``, ``time_unit``) and each
structure's own time points and file sizes (``Structure.time_points``, ``file_bytes_series``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import InputError

SCHEMA = "label-volumes-atlas"
#: 2: every grid is right-handed (``reversed_axis``, ``file_index_to_world`` record how).
#: 3: structures have ``acronym``, ``parent`` and ``id_path``; ``groups`` lists the parents
#: without voxels of their own (hierarchical atlases: BrainGlobe); meshes (``mesh_format``,
#: ``mesh_smoothing``, each structure's ``mesh_file`` and ``triangle_count``) where made.
SCHEMA_VERSION = 3
MANIFEST_NAME = "atlas.json"
STRUCTURES_DIR = "structures"
COMBINED_NAME = "atlas.vdb"
GRID_NAME = "density"
#: The narrow-band signed distance grid beside the density (``convert --level-set``); in the
#: combined file ``<structure name>.<LEVEL_SET_NAME>``. Houdini names its level sets so too.
LEVEL_SET_NAME = "surface"
UNITS = "mm"


@dataclass
class Structure:
    """One structure: its label, name, sRGB colour (0..1) and its grid file and extent."""

    label: int
    name: str
    color: list[float]
    file: str
    voxel_count: int
    bbox_world: list[list[float]]
    #: The atlas's short name (BrainGlobe ``acronym``), or None.
    acronym: str | None = None
    #: The label of the parent structure or group in the atlas's hierarchy, or None.
    parent: int | None = None
    #: Labels from the hierarchy's root down to this structure (the last is its own), or None.
    id_path: list[int] | None = None
    #: Its surface mesh (relative path; a .glb holds every structure as a node named after
    #: it) and the mesh's triangle count, where meshes were made (``convert --meshes``).
    mesh_file: str | None = None
    triangle_count: int | None = None
    #: The grids its file holds, in order: GRID_NAME, and LEVEL_SET_NAME where made.
    grids: list[str] = field(default_factory=lambda: [GRID_NAME])
    #: Its grids' names in the combined file (density first), where one was written.
    combined_grids: list[str] | None = None
    #: Its coarse shape: which of 8^3 cells over ``bbox_world`` hold voxels (hex of packed bits,
    #: see :func:`.grids.density.occupancy_bits`), or None (folders converted before it).
    occupancy: str | None = None
    #: Its grid file's size in bytes as written, or None (folders converted before it). A file
    #: of another size is damaged: refused before it is read (:func:`check_grid_files`).
    file_bytes: int | None = None
    #: A time series only (else None): the time points where it has voxels (indices into
    #: ``Manifest.time_points``), each time point's grid file size in bytes (``file`` is time
    #: point 0's, :meth:`grid_files` lists them all) and each one's mesh file (None where it
    #: has no voxels; ``mesh_file`` is the first). ``voxel_count`` is then the largest over
    #: time, ``bbox_world`` and ``occupancy`` cover every time point, ``triangle_count`` is the
    #: largest.
    time_points: list[int] | None = None
    file_bytes_series: list[int] | None = None
    mesh_file_series: list[str | None] | None = None

    def grid_files(self) -> list[tuple[str, int | None]]:
        """Its grid files (relative paths) and their recorded sizes: one, or one per time
        point of a series (:func:`time_point_file`)."""
        if self.file_bytes_series is None:
            return [(self.file, self.file_bytes)]
        return [(time_point_file(self.file, t), size)
                for t, size in enumerate(self.file_bytes_series)]  # fmt: skip


@dataclass
class Group:
    """A structure of the hierarchy without voxels of its own (``Isocortex``): a parent of
    structures or groups; no grid file."""

    label: int
    name: str
    color: list[float]
    acronym: str | None = None
    parent: int | None = None
    id_path: list[int] | None = None


@dataclass
class Manifest:
    """Everything atlas.json records; geometry matrices are row-major nested lists.

    ``dims``, ``spacing``, ``origin``, ``direction`` and ``index_to_world`` describe the grids
    as written (always right-handed); ``file_index_to_world`` is the label field's own matrix.
    """

    source_path: str
    source_sha256: str
    dims: list[int]
    spacing: list[float]
    origin: list[float]
    direction: list[list[float]]
    space: str
    index_to_world: list[list[float]]
    smooth_sigma_voxels: float
    half_float: bool
    converter_version: str
    structures: list[Structure] = field(default_factory=list)
    #: Parents in the hierarchy without voxels of their own (see :class:`Group`).
    groups: list[Group] = field(default_factory=list)
    combined_file: str | None = None
    #: The file's own index-to-world matrix (it mirrors where ``reversed_axis`` is set).
    file_index_to_world: list[list[float]] | None = None
    #: The index axis (0, 1, 2) stored reversed to make the grids right-handed, or None.
    reversed_axis: int | None = None
    #: The meshes' format (glb, ply, stl, obj) and windowed-sinc iterations, where made.
    mesh_format: str | None = None
    mesh_smoothing: int | None = None
    #: The level sets' half width in voxels (``convert --level-set``), or None.
    level_set_half_width: int | None = None
    #: The newest OpenVDB file format version among the folder's .vdb files (their headers'):
    #: 224 from OpenVDB 12 (Blender 5.0), 225 from OpenVDB 13 (Blender 5.2 LTS).
    vdb_file_version: int | None = None
    #: The default unit distance of the opacity (mm): one voxel's edge, see
    #: :func:`unit_distance_of`; computed from ``index_to_world`` where a folder lacks it.
    unit_distance_mm: float | None = None
    #: How to tell the hemispheres: "symmetric" (the array's left-right midline), the map's
    #: grid file (``hemispheres.vdb``: 1 left, 2 right), or None (:mod:`.grids.hemispheres`).
    hemispheres: str | None = None
    #: A time series only (else None): the time of each time point, in ``time_unit`` ("s").
    time_points: list[float] | None = None
    time_unit: str | None = None
    units: str = UNITS
    grid_name: str = GRID_NAME
    schema: str = SCHEMA
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        if self.unit_distance_mm is None:
            self.unit_distance_mm = unit_distance_of(self.index_to_world)

    def to_json(self) -> dict[str, Any]:
        """The manifest as the JSON object written to atlas.json."""
        data = asdict(self)
        data["source"] = {"path": data.pop("source_path"), "sha256": data.pop("source_sha256")}
        return data

    def structure(self, label: int) -> Structure:
        """The structure with this label (KeyError if absent)."""
        for s in self.structures:
            if s.label == label:
                return s
        raise KeyError(label)


#: Digits of the time point in a series' file names (``structures/3_cell_0007.vdb``).
TIME_DIGITS = 4


def time_suffix(t: int) -> str:
    """What a series' file names end with before their extension: ``_0007``."""
    return f"_{t:0{TIME_DIGITS}d}"


def time_point_file(file: str, t: int) -> str:
    """The file of time point ``t`` of a series whose time point 0 is ``file``
    (``structures/3_cell_0000.vdb`` -> ``structures/3_cell_0007.vdb``)."""
    stem, dot, ext = file.rpartition(".")
    zero = time_suffix(0)
    if not stem.endswith(zero):
        raise ValueError(f"{file!r} is not the first file of a time series")
    return f"{stem[: -len(zero)]}{time_suffix(t)}{dot}{ext}"


def unit_distance_of(index_to_world: list[list[float]]) -> float:
    """The default opacity unit distance (mm) of a grid: the cube root of a voxel's volume,
    ``|det M|^(1/3)`` of the index-to-world matrix's 3x3 part (the geometric mean of the
    spacing for orthogonal axes: 0.032 mm for 32 um voxels, 0.916 mm for 0.8 x 0.8 x 1.2 mm).

    ParaView chooses its default scalar opacity unit distance from the data too (its bounds
    domain ``approximate_cell_length``: the diagonal of the bounds over the cube root of the
    number of cells), so that an opacity means the same fraction per cell whatever the
    units. That expression estimates the mean cell edge of any mesh; on an image, the cube root
    of the mean cell volume *is* the mean cell edge, exactly. ParaView's estimate on an image
    is that edge times (diagonal in voxels) / (voxel count)^(1/3): sqrt(3) for a cube, 5.9 for a
    512 x 512 x 8 slab, so it would depend on the field of view's shape and padding, which say
    nothing about the structures. One voxel does not, and is the scale at which a label field
    resolves anything: an opacity of 0.25 is what one voxel of tissue absorbs, so a structure
    a few voxels thick shows at every scale, micrometre cells as millimetre atlases.
    Rounded to 12 significant digits; ValueError where the matrix has no volume.
    """
    m = np.asarray(index_to_world, dtype=float)
    volume = abs(float(np.linalg.det(m[:3, :3]))) if m.shape[-2:] in ((3, 3), (4, 4)) else 0.0
    if not (math.isfinite(volume) and volume > 0.0):
        raise ValueError(f"index_to_world has no volume: {index_to_world!r}")
    return float(f"{volume ** (1.0 / 3.0):.12g}")  # 0.5, not 0.5000000000000001


def field_manifest(
    field_: Any, *, smooth: float, half: bool, level_set_half_width: int | None, **more: Any
) -> Manifest:
    """A manifest of the (right-handed) label field ``field_``'s geometry and the conversion's
    settings, without sources or structures yet (``more``: other fields)."""
    m = field_.index_to_world()
    file_m = field_.file_index_to_world if field_.file_index_to_world is not None else m
    return Manifest(
        source_path="",
        source_sha256="",
        dims=list(field_.dims),
        spacing=[float(s) for s in field_.spacing],
        origin=[float(o) for o in field_.origin],
        direction=_rows(field_.direction),
        space=field_.space,
        index_to_world=_rows(m),
        smooth_sigma_voxels=float(smooth),
        half_float=half,
        converter_version=__version__,
        file_index_to_world=_rows(file_m),
        reversed_axis=field_.reversed_axis,
        level_set_half_width=level_set_half_width,
        **more,
    )


def _rows(matrix: Any) -> list[list[float]]:
    """A matrix as row-major nested lists of Python floats (for JSON)."""
    return [[float(v) for v in row] for row in matrix]


def write_manifest(manifest: Manifest, folder: Path) -> Path:
    """Write atlas.json into folder and return its path."""
    path = Path(folder) / MANIFEST_NAME
    path.write_text(json.dumps(manifest.to_json(), indent=1) + "\n", encoding="utf-8")
    return path


def is_atlas_folder(path: Path) -> bool:
    """True where path is a folder holding a manifest."""
    return (Path(path) / MANIFEST_NAME).is_file()


def read_manifest(folder: Path) -> Manifest:
    """Read and check atlas.json of a converted folder; InputError if absent or unusable."""
    path = Path(folder) / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"not a converted atlas folder (no {MANIFEST_NAME}): {folder}") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from None
    if data.get("schema") != SCHEMA:
        raise InputError(f"{path} is not a Label Volumes manifest")
    version = data.get("schema_version", 0)
    if not isinstance(version, int) or version > SCHEMA_VERSION:
        raise InputError(
            f"{path} has schema version {version}; this version reads up to "
            f"{SCHEMA_VERSION}: update Label Volumes"
        )
    if version < SCHEMA_VERSION:
        raise InputError(
            f"{folder} was converted by an older Label Volumes (schema version {version}, "
            f"now {SCHEMA_VERSION}): convert the label field again"
        )
    unit = data.get("unit_distance_mm")  # older folders: None, computed from the geometry
    if unit is not None and not (
        isinstance(unit, int | float) and not isinstance(unit, bool) and math.isfinite(unit)
        and unit > 0
    ):  # fmt: skip
        raise InputError(f"{path}: unit_distance_mm must be a positive number of mm, got {unit!r}")
    try:
        source = data.pop("source")
        structures = [Structure(**s) for s in data.pop("structures")]
        groups = [Group(**g) for g in data.pop("groups", [])]
        return Manifest(
            source_path=source["path"],
            source_sha256=source["sha256"],
            structures=structures,
            groups=groups,
            **data,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} is incomplete or malformed: {exc}") from None


def check_grid_files(folder: Path, manifest: Manifest) -> None:
    """Raise InputError where a structure's grid file (every time point's, of a series) is
    missing or not the size atlas.json records: OpenVDB's reader (Blender's too) can hang and
    take all the memory there is on a file cut short, so a damaged file is refused from its
    size, before anything reads it."""
    for s in manifest.structures:
        for file, recorded in s.grid_files():
            path = Path(folder) / file
            try:
                size = path.stat().st_size
            except OSError:
                raise InputError(f"the atlas's grid file is missing: {path}") from None
            if recorded is not None and size != recorded:
                raise InputError(
                    f"{path} is damaged: {size} bytes, where atlas.json records {recorded} "
                    "bytes (convert the atlas again)"
                )

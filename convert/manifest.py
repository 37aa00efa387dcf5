"""The output folder's contract: file names, the grid name and the JSON manifest (atlas.json).

Other tools (the add-on, Houdini, scripts) read converted folders through this schema alone:
```
OUT/atlas.json                          the manifest (this module)
OUT/structures/<label>_<safe_name>.vdb  one FloatGrid named GRID_NAME per structure
OUT/atlas.vdb                           optional: every structure as a grid named after it
```
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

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
    units: str = UNITS
    grid_name: str = GRID_NAME
    schema: str = SCHEMA
    schema_version: int = SCHEMA_VERSION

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
    except (KeyError, TypeError) as exc:
        raise InputError(f"{path} is incomplete or malformed: {exc}") from None

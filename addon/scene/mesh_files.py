"""Where an atlas's surface meshes are on disk, made on demand where the folder has none (no bpy).

An atlas converted with ``--meshes`` records each structure's ``mesh_file`` in atlas.json. For
an atlas without meshes they are made once from the label field the manifest names
(``source.path``, at the pyramid level it was converted at: :func:`source_field`) with the
converter's defaults (:class:`~..convert.mesh.export.MeshOptions`):
into the atlas folder, recorded in its manifest, where that folder is writable; otherwise into
the cache (``<cache>/meshes-<key>/``, beside the cached atlases, with a ``meshes.json`` mapping
labels to files). Meshes are read with :func:`~..convert.mesh_io.read_mesh_file`, world mm.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ...convert.errors import InputError
from ...convert.labelfield import LabelField
from ...convert.manifest import Manifest, read_manifest, write_manifest
from ...convert.mesh.extract import Mesh
from ...convert.progress import Say, say_nothing

MESH_INDEX = "meshes.json"


def cached_mesh_folder(folder: Path, manifest: Manifest) -> Path:
    """The cache folder for the meshes of a read-only atlas folder."""
    from ...convert.cache import cache_root

    key = hashlib.sha256(f"{Path(folder).resolve()}\n{manifest.source_sha256}".encode())
    return cache_root() / f"meshes-{key.hexdigest()[:16]}"


def recorded_files(folder: Path, manifest: Manifest) -> dict[int, Path]:
    """The mesh file of each structure whose mesh exists: from the manifest, else the cache."""
    files = {
        s.label: Path(folder) / s.mesh_file
        for s in manifest.structures
        if s.mesh_file and (Path(folder) / s.mesh_file).is_file()
    }
    if files:
        return files
    cached = cached_mesh_folder(folder, manifest)
    try:
        index = json.loads((cached / MESH_INDEX).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {
        int(label): cached / name
        for label, name in index.get("files", {}).items()
        if (cached / name).is_file()
    }


def make_mesh_files(folder: Path, say: Say = say_nothing) -> dict[int, Path]:
    """Make the meshes of every structure of the atlas in ``folder`` from its label field;
    returns each label's mesh file. InputError where the label field is gone."""
    from ...convert.mesh.export import MeshOptions, record_meshes, structure_rows, write_meshes

    folder = Path(folder)
    manifest = read_manifest(folder)
    source = Path(manifest.source_path)
    if not source.exists():
        raise InputError(
            f"the atlas {folder} has no meshes and its label field {source} is gone: convert "
            "it again with --meshes"
        )
    writable = os.access(folder, os.W_OK)
    target = folder if writable else cached_mesh_folder(folder, manifest)
    say(
        f"making meshes of {len(manifest.structures)} structures from {source.name} into "
        f"{target} (once)"
    )
    start = time.perf_counter()
    field = source_field(folder, manifest)
    rows = structure_rows(manifest)
    options = MeshOptions()
    if writable:
        written = write_meshes(field, rows, folder, options)
        record_meshes(manifest, written, options)
        write_manifest(manifest, folder)
        files = {label: folder / w.file for label, w in written.items()}
    else:
        target.mkdir(parents=True, exist_ok=True)
        written = write_meshes(field, rows, target, options, subdir="")
        index = {"folder": str(folder), "files": {str(k): w.file for k, w in written.items()}}
        (target / MESH_INDEX).write_text(json.dumps(index, indent=1) + "\n", encoding="utf-8")
        files = {label: target / w.file for label, w in written.items()}
    say(f"made {len(files)} meshes in {time.perf_counter() - start:.1f} s")
    return files


def source_field(folder: Path, manifest: Manifest) -> LabelField:
    """The label field (right-handed) an atlas was converted from, at the pyramid level it was
    converted at: an OME-Zarr image's levels are tried in turn for the one whose voxels are the
    manifest's (chunked sources are meshed a slab of chunks at a time). InputError where no
    level (or the file) holds them any more."""
    from ...convert.errors import ArgumentError
    from ...convert.readers import format_of, read_label_field

    source = Path(manifest.source_path)
    fmt = format_of(source)
    levels = itertools.count() if fmt is not None and fmt.pyramid else [None]
    for level in levels:
        try:
            field = read_label_field(source, level=level).right_handed()
        except ArgumentError:  # past the coarsest level
            break
        same = list(field.dims) == list(manifest.dims) and np.allclose(
            field.index_to_world(), np.asarray(manifest.index_to_world, float)
        )
        if same:
            return field
    raise InputError(
        f"the atlas {folder} has no meshes and its label field {source} no longer holds the "
        "voxels it was converted from: convert it again with --meshes"
    )


def mesh_files(folder: Path, say: Say = say_nothing) -> dict[int, Path]:
    """Each structure's mesh file, made first where the atlas has none."""
    files = recorded_files(folder, read_manifest(folder))
    return files or make_mesh_files(folder, say)


def read_meshes(
    folder: Path, labels: Iterable[int], names: dict[int, str], say: Say = say_nothing
) -> dict[int, Mesh]:
    """The meshes (world mm) of ``labels`` (``names``: each label's structure name, the node
    names of a .glb); made on demand. Labels without a mesh (no boundary) are left out."""
    from ...convert.mesh.files import read_mesh_file

    files = mesh_files(Path(folder), say)
    wanted = [label for label in labels if label in files]
    by_file: dict[Path, list[int]] = {}
    for label in wanted:
        by_file.setdefault(files[label], []).append(label)
    out: dict[int, Mesh] = {}
    for path, group in by_file.items():
        meshes = read_mesh_file(path)
        for label in group:
            mesh = meshes.get(names[label]) if len(meshes) > 1 else next(iter(meshes.values()))
            if mesh is not None:
                out[label] = mesh
    return out

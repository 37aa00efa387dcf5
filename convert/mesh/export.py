"""Meshes of an atlas: written beside the grids (``convert --meshes``) or alone (``mesh``).

Folder layout: ``OUT/meshes/atlas.glb`` (glb: every structure a named node) or
``OUT/meshes/<label>_<safe_name>.<ply|stl|obj>``; each structure in atlas.json records its
``mesh_file`` and ``triangle_count``, the manifest the ``mesh_format`` and ``mesh_smoothing``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError
from ..labelfield import LabelField, present_labels
from ..manifest import Manifest
from ..readers import Peak, check_run_fits
from ..tables.structures import safe_name
from .extract import DEFAULT_MESH_SMOOTHING, Mesh, check_mesh_options, extract_meshes
from .files import COMBINED_GLB, FORMATS, MESHES_DIR, write_glb, write_obj, write_ply, write_stl

#: A mesh run's peak memory beside its label array (:class:`.readers.Peak`), measured with
#: ``/usr/bin/time`` (max RSS less the 107 MB a 16^3 ``label-volumes mesh`` takes: the
#: imports, VTK's included) on the 256^3 NIfTI fields of :data:`..pipeline.CONVERT_PEAK`, in
#: MB (the same in repeated runs):
#:
#:     field (uint16 unless said)    labelled  peak  x raw  B/voxel  estimate
#:     ball of 300 parcels               38 %   235    7.0     14.0      120
#:       --labels 1-10 (10 parcels)       0 %    49    1.4      2.9       44
#:     the same, uint32                  38 %   312    4.7     18.6      271
#:     cube of 294 blocks               100 %   270    8.1     16.1      245
#:     300 cells (radius 3-5)             1 %    52    1.6      3.1       45
#:
#: VTK's surface nets classify every voxel (under 1 B each) and are given an int64 copy of
#: uint32 labels (7-8 B a voxel); the rest is the shared mesh (its points, quads, label
#: pairs, smoothed copy and the split into structures), which grows with the structures'
#: surface more than their volume. The estimate charges less than the least measured per
#: labelled voxel (12 B), so it refuses no run that fits; ``--labels`` meshes only the
#: labels asked for.
MESH_PEAK = Peak(
    "meshing it", per_voxel=0.6, per_labelled=12.0, wide_copy=7.0,
    advice="mesh fewer structures (--labels)",
)  # fmt: skip


@dataclass
class MeshOptions:
    """What ``--meshes``, ``--mesh-smoothing`` and ``--decimate`` ask for."""

    format: str = "glb"
    smoothing: int = DEFAULT_MESH_SMOOTHING
    decimate: float | None = None

    def check(self) -> None:
        """ArgumentError (exit 2) for an unknown format or unusable values."""
        if self.format not in FORMATS:
            raise ArgumentError(f"mesh format {self.format!r} is not one of {', '.join(FORMATS)}")
        check_mesh_options(self.smoothing, self.decimate)


@dataclass
class WrittenMesh:
    """Where one structure's mesh went."""

    file: str  # relative to the folder it was written into
    triangle_count: int


def write_meshes(
    field: LabelField,
    structures: Sequence[tuple[int, str, tuple[float, float, float]]],
    folder: Path,
    options: MeshOptions,
    *,
    subdir: str = MESHES_DIR,
    glb_name: str = COMBINED_GLB,
    suffix: str = "",
    progress: Callable[[str], None] = lambda step: None,
) -> dict[int, WrittenMesh]:
    """Extract and write the meshes of (label, name, sRGB colour) structures into folder
    (``suffix`` ends the names of ply, stl and obj files: a series' ``_0007``)."""
    options.check()
    meshes = extract_meshes(
        field,
        [label for label, _, _ in structures],
        smoothing=options.smoothing,
        decimate=options.decimate,
        progress=progress,
    )
    return write_mesh_files(meshes, structures, folder, options, subdir=subdir,
                            glb_name=glb_name, suffix=suffix, progress=progress)  # fmt: skip


def write_mesh_files(
    meshes: dict[int, Mesh],
    structures: Sequence[tuple[int, str, tuple[float, float, float]]],
    folder: Path,
    options: MeshOptions,
    *,
    subdir: str = MESHES_DIR,
    glb_name: str = COMBINED_GLB,
    suffix: str = "",
    progress: Callable[[str], None] = lambda step: None,
) -> dict[int, WrittenMesh]:
    """Write the meshes (by label) of (label, name, sRGB colour) structures into folder."""
    target = Path(folder) / subdir if subdir else Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    prefix = f"{subdir}/" if subdir else ""
    progress(f"writing {options.format}")
    written: dict[int, WrittenMesh] = {}
    present = [(lab, name, color, meshes[lab]) for lab, name, color in structures if lab in meshes]
    if options.format == "glb":
        write_glb(target / glb_name, present)
        for label, _, _, mesh in present:
            written[label] = WrittenMesh(prefix + glb_name, mesh.triangle_count)
        return written
    for label, name, color, mesh in present:
        stem = f"{label}_{safe_name(name)}{suffix}"
        path = target / f"{stem}.{options.format}"
        _write_one(path, mesh, name, color, options.format)
        written[label] = WrittenMesh(prefix + path.name, mesh.triangle_count)
    return written


def structure_rows(manifest: Manifest) -> list[tuple[int, str, tuple[float, float, float]]]:
    """(label, name, sRGB colour) of every structure of a manifest, as write_meshes takes them."""
    return [(s.label, s.name, (s.color[0], s.color[1], s.color[2])) for s in manifest.structures]


def record_meshes(manifest: Manifest, written: dict[int, WrittenMesh], options: MeshOptions):
    """Record each structure's mesh file and triangle count, and the options, in the manifest
    (paths as ``written`` gives them: relative to the atlas folder)."""
    for s in manifest.structures:
        if s.label in written:
            s.mesh_file, s.triangle_count = written[s.label].file, written[s.label].triangle_count
    manifest.mesh_format, manifest.mesh_smoothing = options.format, options.smoothing


def _write_one(path: Path, mesh: Mesh, name: str, color, fmt: str) -> None:
    if fmt == "ply":
        write_ply(path, mesh, color)
    elif fmt == "stl":
        write_stl(path, mesh, name)
    else:
        write_obj(path, mesh, name, color)


@dataclass
class MeshResult:
    """What ``label-volumes mesh`` produced, for the closing summary."""

    out: Path
    structures: int
    triangles: int
    seconds: float

    def summary(self) -> str:
        """The one-line closing summary."""
        return (
            f"wrote {self.structures} meshes, {self.triangles} triangles to {self.out} "
            f"in {self.seconds:.1f} s"
        )


def make_meshes(
    source: Path,
    out: Path,
    *,
    colors: Path | None = None,
    labels: set[int] | None = None,
    options: MeshOptions | None = None,
    force: bool = False,
    treat_as_labels: bool = False,
    level: int | None = None,
    voxel_size: float | None = None,
    progress: Callable[[str], None] = lambda step: None,
    warn: Callable[[str], None] = lambda message: None,
    info: Callable[[str], None] = lambda message: None,
) -> MeshResult:
    """``label-volumes mesh``: meshes alone, into OUT (a folder, or a .glb file), atomically.

    ``level`` or ``voxel_size`` choose an OME-Zarr pyramid level (as for ``convert``); ``info``
    hears what the reader chose."""
    from ..output import atomic_file, atomic_folder, check_output_file, check_output_folder
    from ..readers import read_label_field
    from ..tables.read import read_color_table
    from ..tables.structures import resolve_structures

    start = time.perf_counter()
    options = options or MeshOptions()
    out = Path(out)
    single = out.suffix.lower() == ".glb"
    if out.suffix.lower() in (".ply", ".stl", ".obj"):
        raise ArgumentError(
            f"-o {out}: {out.suffix} meshes are one file per structure: give a folder (with "
            f"--format {out.suffix[1:].lower()}), or a .glb file for all of them in one"
        )
    if single:
        options.format = "glb"
    options.check()
    if single:
        check_output_file(out, force)  # before the long read: fail fast
    else:
        check_output_folder(out, force, Path(source), colors)
    table = read_color_table(colors) if colors is not None else None
    field = read_label_field(source, level=level, voxel_size=voxel_size, peak=MESH_PEAK)
    for line in field.notes:
        info(line)
    present, meshes = _field_meshes(field, labels, treat_as_labels, options, progress, warn)
    named, warnings = resolve_structures(present, table, field.segments or None)
    for message in warnings:
        warn(message)
    rows = [(label, *named[label]) for label in present]
    if single:
        with atomic_file(out, force) as tmp:
            written = write_mesh_files(
                meshes, rows, tmp.parent, options, subdir="", glb_name=tmp.name, progress=progress
            )
    else:
        with atomic_folder(out, force) as tmp:
            written = write_mesh_files(meshes, rows, tmp, options, subdir="", progress=progress)
    triangles = sum(w.triangle_count for w in written.values())
    return MeshResult(out, len(written), triangles, time.perf_counter() - start)


def _field_meshes(
    field: LabelField,
    labels: set[int] | None,
    treat_as_labels: bool,
    options: MeshOptions,
    progress: Callable[[str], None],
    warn: Callable[[str], None],
) -> tuple[list[int], dict[int, Mesh]]:
    """The labels to mesh (those present, or of ``labels``, warning about the rest) and their
    meshes. A field in memory is checked first (an MRI given by mistake is refused quickly); a
    chunked one is read once, its labels found while it is meshed."""
    from ..grids.chunked import ChunkedLabels
    from ..labelcheck import check_label_field
    from ..tables.structures import select_labels

    mesh = {"smoothing": options.smoothing, "decimate": options.decimate, "progress": progress}
    if isinstance(field.labels, ChunkedLabels):
        meshes = extract_meshes(field.right_handed(), labels, **mesh)
        found = sorted(meshes) or ([0] if labels else [])  # 0: none asked for, not "all 0"
        return select_labels(found, labels, warn), meshes
    if labels is None and not treat_as_labels:
        check_label_field(field.labels, field.source or Path())
    check_run_fits(field.source or Path(), field.labels, MESH_PEAK, labels)
    field = field.right_handed()
    present = select_labels([int(v) for v in present_labels(field.labels)], labels, warn)
    return present, extract_meshes(field, present, **mesh)

"""The whole conversion: label field + colour table -> output folder, atomically.

Everything is written into a temporary sibling of the output folder, which is renamed into place
only when every grid and the manifest are written: a failure leaves the output as it was.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

from .digest import file_sha256
from .errors import ArgumentError
from .export import write_combined
from .grids.chunked import ChunkedLabels, group_chunked, survey
from .grids.density import DensityBlock, LabelVoxels, group_voxels
from .grids.hemispheres import write_hemispheres
from .grids.levelset import HALF_WIDTH, LevelSetBlock
from .grids.smoothing import DEFAULT_SMOOTH, check_smooth
from .grids.structures import smoothed_in_order, structure_grids
from .labelcheck import check_label_field
from .labelfield import LabelField
from .manifest import (
    COMBINED_NAME,
    STRUCTURES_DIR,
    Group,
    Manifest,
    Structure,
    field_manifest,
    write_manifest,
)
from .mesh.export import MESH_PEAK, MeshOptions, record_meshes, structure_rows, write_meshes
from .output import atomic_folder, check_output_folder
from .progress import Progress, no_progress
from .ranges import parse_range
from .readers import Peak, check_run_fits, read_label_field
from .series import Source, convert_series, one_path, open_series
from .tables.read import read_color_table
from .tables.structures import resolve_structures, safe_name, select_labels
from .vdb import newest_file_version, openvdb


@dataclass
class ConvertOptions:
    """What `label-volumes convert` can be asked for."""

    colors: Path | None = None
    smooth: float = DEFAULT_SMOOTH
    combined: bool = False
    half: bool = False
    #: Also write each structure's level set (a narrow-band signed distance) beside its density.
    level_set: bool = False
    labels: set[int] | None = None
    force: bool = False
    #: Skip the intensity-image check (see labelcheck.py); also skipped when labels are chosen.
    treat_as_labels: bool = False
    #: Also write surface meshes (``--meshes``), or None.
    meshes: MeshOptions | None = None
    #: The OME-Zarr pyramid level to read, or the largest voxel size (mm) wanted (one of them).
    level: int | None = None
    voxel_size: float | None = None
    #: Seconds between the time points of a label field over time (``--time-step``), or None
    #: for its own step (a 4D NIfTI's, an OME-Zarr t axis'), else 1 s (see :mod:`.series`).
    time_step: float | None = None


@dataclass
class ConvertResult:
    """What a conversion produced, for the closing summary."""

    out: Path
    manifest: Manifest
    voxels: int
    bytes_written: int
    seconds: float
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """The one-line closing summary (of a series: its time points too)."""
        mb, times = self.bytes_written / 1e6, self.manifest.time_points
        return (
            f"wrote {len(self.manifest.structures)} structures, {self.voxels} voxels, "
            + (f"{len(times)} time points, " if times is not None else "")
            + f"{mb:.1f} MB to {self.out} in {self.seconds:.1f} s"
        )


#: A conversion's peak memory beside its label array (:class:`.readers.Peak`). Max RSS
#: (``/usr/bin/time``, less the 81 MB of a 16^3 conversion; ``--meshes``: the 107 MB of a 16^3
#: ``mesh``) of 256^3 NIfTI fields, 34 MB raw as uint16: peak MB (x raw) / estimate MB:
#:
#:     ball of 300 parcels (38 % labelled)  157-182 (4.7-5.4) / 143; uint32 226 (3.4) / 176
#:       --half, --level-set 169 (5.0) / 143; --combined 301 (9.0) / 168
#:       --labels 1-10 70 (2.1) / 40; --meshes 355 (10.6) / 143
#:     cube of 294 blocks (100 %)  443-467 (13.2-13.9) / 309
#:       --labels 1-10 (6 %) 102 (3.0) / 56; --combined 487 (14.5) / 376; --meshes 440 (13.1) / 309
#:     300 cells (1 %)  45 (1.3) / 42; --meshes 93 (2.8) / 45
#:
#: The peak is sorting the labelled voxels by label (``group_voxels``, two slabs on two
#: threads: 18-28 B a voxel while sorting, varying with how the threads overlap, 10 B once
#: sorted); the structures' boxes add little, ``--half`` and ``--level-set`` nothing
#: measurable. ``--combined`` holds every grid until atlas.vdb is written (1-4 B a labelled
#: voxel for compact blocks, 20 for thin parcels); ``--labels`` sorts only the voxels asked
#: for. The estimate charges less than the least measured (16 B a labelled voxel, 4 more with
#: ``--combined``; with ``--meshes`` the larger of the two parts'), refusing nothing that fits.
CONVERT_PEAK = Peak(
    "converting it", per_voxel=0.4, per_labelled=16.0, advice="convert fewer structures (--labels)"
)
COMBINED_PER_LABELLED = 4.0


def conversion_peak(options: ConvertOptions) -> Peak:
    """The peak memory model of a conversion with these options (see :data:`CONVERT_PEAK`)."""
    advice = [CONVERT_PEAK.advice]
    advice += ["without --combined"] if options.combined else []
    meshes = options.meshes is not None
    advice += ["without --meshes (label-volumes mesh makes them apart)"] if meshes else []
    per_labelled = CONVERT_PEAK.per_labelled + (COMBINED_PER_LABELLED if options.combined else 0)
    return replace(CONVERT_PEAK, per_labelled=per_labelled, advice=", or ".join(advice),
                   then=MESH_PEAK if meshes else None)  # fmt: skip


#: The widest label range --labels takes (labels are at most 32-bit; a set of them is built).
MAX_LABEL_RANGE = 1_000_000


def parse_label_list(text: str) -> set[int]:
    """Parse ``1,4,10-20`` into a set of labels; ArgumentError (exit 2) on anything else."""
    if not text.strip():
        raise ArgumentError("--labels: empty list (give labels like 1,4,10-20)")
    labels: set[int] = set()
    for part in text.split(","):
        bounds = parse_range(part)
        if bounds is None:
            raise ArgumentError(f"--labels: '{part.strip()}' is not a label or a range like 10-20")
        lo, hi = bounds
        if lo > hi:
            raise ArgumentError(f"--labels: the range '{part.strip()}' runs backwards")
        if hi - lo >= MAX_LABEL_RANGE:
            raise ArgumentError(
                f"--labels: the range '{part.strip()}' spans more than {MAX_LABEL_RANGE:,} labels"
            )
        labels.update(range(lo, hi + 1))
    if 0 in labels:
        raise ArgumentError("--labels: 0 is the background, not a structure")
    return labels


def convert(
    source: Source,
    out: str | Path,
    options: ConvertOptions | None = None,
    *,
    progress: Progress = no_progress,
    warn: Callable[[str], None] = lambda message: None,
    info: Callable[[str], None] = lambda message: None,
) -> ConvertResult:
    """Convert a label field (or one over time: series/) into OUT (see manifest.py) and return
    a summary; ``info`` hears what the reader chose (an OME-Zarr pyramid level, a time step)."""
    steps = iter_convert(source, out, options, warn=warn, info=info)
    while True:
        try:
            done, total, what = next(steps)
        except StopIteration as stop:
            return stop.value
        progress(done, total, what)


def iter_convert(
    source: Source,
    out: str | Path,
    options: ConvertOptions | None = None,
    *,
    warn: Callable[[str], None] = lambda message: None,
    info: Callable[[str], None] = lambda message: None,
) -> Generator[tuple[int, int, str], None, ConvertResult]:
    """The conversion as steps: yields (done, total, structure name) after each structure and
    returns the ConvertResult. Closing the generator early (``.close()``, a cancel) removes
    everything it wrote and leaves OUT as it was."""
    options = options or ConvertOptions()
    start = time.perf_counter()
    series = open_series(
        source, time_step=options.time_step, level=options.level, voxel_size=options.voxel_size
    )  # a label field over time, or None
    source, out = series.source if series else one_path(source), Path(out)
    check_smooth(options.smooth)
    if options.meshes is not None:
        options.meshes.check()
    check_output_folder(out, options.force, source, options.colors)  # before the long read
    table = read_color_table(options.colors) if options.colors is not None else None
    peak = conversion_peak(options)
    if series is not None:  # one time point at a time: convert/series/
        manifest, voxels, size, warnings = yield from convert_series(
            series, out, table, peak, options, warn, info
        )
        return ConvertResult(out, manifest, voxels, size, time.perf_counter() - start, warnings)
    field_ = read_label_field(source, level=options.level, voxel_size=options.voxel_size, peak=peak)
    for line in field_.notes:
        info(line)
    hierarchical = any(s.id_path for s in field_.segments.values())
    chunked = isinstance(field_.labels, ChunkedLabels)
    if options.labels is None and not (options.treat_as_labels or hierarchical or chunked):
        check_label_field(field_.labels, source)  # before the heavy work: fail fast
    if not chunked:  # the header said the volume fits; its labelled voxels say if the run does
        check_run_fits(source, field_.labels, peak, options.labels)
    field_ = field_.right_handed()
    if chunked:
        found = survey(field_.labels)
        present = select_labels(found.labels.tolist(), options.labels, warn)
        stream = group_chunked(field_.labels, found, set(present))
    else:
        grouped = group_voxels(field_.labels, wanted=options.labels)
        groups = _select(list(grouped), options.labels, warn)
        present = [g.label for g in groups]
        stream = _largest_first(groups)
        del groups  # each structure's voxels go once its grid is written, before any meshes
    structures, warnings = resolve_structures(present, table, field_.segments or None)
    for message in warnings:
        warn(message)
    yield 0, len(present), "read " + source.name
    # atomic_folder also cleans up on GeneratorExit: a cancelled conversion leaves nothing
    with atomic_folder(out, options.force) as tmp:
        manifest = yield from _write_atlas(field_, stream, len(present), structures, tmp, options)
        if options.meshes is not None:
            yield len(present), len(present), "meshes"
            _add_meshes(manifest, field_, tmp, options.meshes)
        manifest.groups = hierarchy_groups(manifest.structures, field_)
        manifest.hemispheres = write_hemispheres(field_.hemispheres, field_.index_to_world(), tmp)
        manifest.source_path = str(source.resolve())
        manifest.source_sha256 = file_sha256(source)
        write_manifest(manifest, tmp)
        size = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
    voxels = sum(s.voxel_count for s in manifest.structures)
    return ConvertResult(out, manifest, voxels, size, time.perf_counter() - start, warnings)


def _largest_first(groups: list[LabelVoxels]) -> Iterator[LabelVoxels]:
    """The groups, largest first (ties in label order), each let go once handed over."""
    groups.sort(key=lambda g: -g.count)
    groups.reverse()
    while groups:
        yield groups.pop()


def _add_meshes(manifest: Manifest, field_: LabelField, folder: Path, options: MeshOptions):
    """Write every structure's mesh into folder/meshes and record it in the manifest."""
    written = write_meshes(field_, structure_rows(manifest), folder, options)
    record_meshes(manifest, written, options)


def _select(
    groups: list[LabelVoxels], wanted: set[int] | None, warn: Callable[[str], None]
) -> list[LabelVoxels]:
    """The groups of the labels to convert (``group_voxels`` gave only those of ``wanted``)."""
    chosen = set(select_labels([g.label for g in groups], wanted, warn, filtered=True))
    return [g for g in groups if g.label in chosen]


def hierarchy_groups(entries: list[Structure], field_: LabelField) -> list[Group]:
    """Give the structures their acronym, parent and id path from the atlas's hierarchy and
    return the ancestors without voxels of their own, as groups (root first)."""
    segments = field_.segments
    present = {s.label for s in entries}
    wanted: dict[int, None] = {}
    for s in entries:
        seg = segments.get(s.label)
        if seg is None or not seg.id_path:
            continue
        s.acronym, s.parent, s.id_path = seg.acronym, seg.parent, list(seg.id_path)
        for ancestor in seg.id_path[:-1]:
            if ancestor not in present:
                wanted[ancestor] = None
    groups = []

    def depth(v: int) -> int:
        return len(getattr(segments.get(v), "id_path", None) or ())

    for label in sorted(wanted, key=lambda v: (depth(v), v)):
        seg = segments.get(label)
        if seg is None:
            continue
        color = [float(c) for c in (seg.color or (0.5, 0.5, 0.5))]
        path = list(seg.id_path) if seg.id_path else None
        groups.append(Group(label, seg.name, color, seg.acronym, seg.parent, path))
    return groups


def _write_atlas(
    field_: LabelField,
    stream: Iterator[LabelVoxels],
    total: int,
    structures: dict[int, tuple[str, tuple[float, float, float]]],
    folder: Path,
    options: ConvertOptions,
) -> Generator[tuple[int, int, str], None, Manifest]:
    """Write one grid per structure as ``stream`` hands them over (the in-memory path: largest
    first; the chunked path: as each completes); the manifest lists them by label."""
    m = field_.index_to_world()
    (folder / STRUCTURES_DIR).mkdir()
    source_name = field_.source.name if field_.source else ""

    def write(
        g: LabelVoxels, block: DensityBlock, surface: LevelSetBlock | None
    ) -> tuple[Structure, list]:
        name, color = structures[g.label]
        grids = structure_grids(block, surface, m, _metadata(g, name, color, source_name),
                                options.half)  # fmt: skip
        rel = f"{STRUCTURES_DIR}/{g.label}_{safe_name(name)}.vdb"
        openvdb().write(str(folder / rel), grids=grids)
        entry = Structure(g.label, name, [float(c) for c in color], rel, g.count, block.bbox_world,
                          occupancy=block.occupancy,
                          file_bytes=(folder / rel).stat().st_size)  # fmt: skip
        entry.grids = [grid.name for grid in grids]
        return entry, (grids if options.combined else [])

    # in the stream's order, smoothed in worker threads (.grids.structures)
    results: dict[int, tuple[Structure, list]] = {}
    for g, block, surface in smoothed_in_order(stream, field_.dims, m, options.smooth,
                                               options.level_set):  # fmt: skip
        results[g.label] = write(g, block, surface)
        yield len(results), total, results[g.label][0].name
    order = sorted(results)
    entries = [results[label][0] for label in order]
    combined = None
    if options.combined:
        combined = COMBINED_NAME
        kept = [results[label][1] for label in order]
        level_sets = [grids[1] if len(grids) > 1 else None for grids in kept]
        write_combined([grids[0] for grids in kept], entries, folder / COMBINED_NAME, level_sets)
    return field_manifest(
        field_, smooth=options.smooth, half=options.half,
        level_set_half_width=HALF_WIDTH if options.level_set else None,
        structures=entries, combined_file=combined,
        vdb_file_version=newest_file_version(folder.rglob("*.vdb")),
    )  # fmt: skip


def _metadata(g: LabelVoxels, name: str, color, source_name: str) -> dict[str, object]:
    """The metadata of a structure's grids."""
    return {
        "label": g.label,
        "structure_name": name,
        "color": tuple(float(c) for c in color),
        "source": source_name,
        "voxel_count": g.count,
    }

"""The conversion of a label field over time: one time point at a time into one atlas folder.

Each time point is read (:meth:`.sources.TimeSeries.frames`), grouped by label as a 3D field
is (in memory, or chunk by chunk for OME-Zarr), its structures' grids written into files named
for the time point, its meshes made (``--meshes``), and let go before the next is read: memory
holds one time point. A label is one structure throughout (named at its first time point:
:class:`..tables.structures.SeriesNames`). At the end every structure gets an empty grid file
at the time points where it has no voxels, and atlas.json lists the structures once each
(:mod:`.tracks`), with the times. ``--combined`` is refused: one atlas.vdb per time point would
be another kind of sequence, whose grids come and go with the structures.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from ..digest import files_sha256
from ..errors import ArgumentError
from ..grids.chunked import ChunkedLabels, group_chunked, survey
from ..grids.density import LabelVoxels, group_voxels
from ..grids.levelset import HALF_WIDTH
from ..labelcheck import check_label_field
from ..labelfield import LabelField
from ..manifest import STRUCTURES_DIR, Manifest, field_manifest, time_suffix, write_manifest
from ..mesh.export import write_meshes
from ..mesh.files import COMBINED_GLB
from ..output import atomic_folder, check_output_keeps_inputs
from ..readers import Peak, check_run_fits
from ..tables.read import ColorTable
from ..tables.structures import SeriesNames, resolve_structures, select_labels
from ..vdb import newest_file_version
from .sources import TimeSeries
from .timepoint import structure_file, write_empty, write_time_point
from .tracks import Track

if TYPE_CHECKING:
    from ..pipeline import ConvertOptions

#: What the conversion returns to pipeline.py: the manifest, voxels, bytes written, warnings.
Converted = tuple[Manifest, int, int, list[str]]


def convert_series(
    series: TimeSeries,
    out: Path,
    table: ColorTable | None,
    peak: Peak,
    options: ConvertOptions,
    warn: Callable[[str], None],
    info: Callable[[str], None],
) -> Generator[tuple[int, int, str], None, Converted]:
    """Convert ``series`` into OUT (pipeline.iter_convert has checked the options and OUT):
    yields (time points done, time points, what) as it goes; closing it early removes
    everything written."""
    if options.combined:
        raise ArgumentError(
            f"--combined: {series.source.name} is a label field over time, whose structures "
            "come and go; convert it without --combined"
        )
    for file in series.files:
        check_output_keeps_inputs(out, file, options.colors)
    for line in series.notes:
        info(line)
    with atomic_folder(out, options.force) as tmp:
        run = _Run(series, tmp, table, peak, options, info)
        frames = series.frames(peak)
        for t in range(series.count):
            yield t, series.count, f"reading time point {t}"
            yield from run.time_point(t, next(frames))  # the field is let go once converted
        del frames
        yield series.count, series.count, "empty grids and manifest"
        manifest, warnings = run.finish(warn)
        size = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
    voxels = sum(s.voxel_count for s in manifest.structures)
    return manifest, voxels, size, warnings


class _Run:
    """A series' conversion in progress: its structures' tracks, names and manifest."""

    def __init__(self, series: TimeSeries, folder: Path, table: ColorTable | None, peak: Peak,
                 options: ConvertOptions, info: Callable[[str], None]) -> None:  # fmt: skip
        self.series, self.folder, self.table, self.peak = series, folder, table, peak
        self.options, self.info = options, info
        self.names = SeriesNames(table)
        self.tracks: dict[int, Track] = {}
        self.manifest: Manifest | None = None
        self.first_segments: dict = {}
        self.checked = options.labels is not None or options.treat_as_labels
        self.said: set[str] = set(series.notes)
        (folder / STRUCTURES_DIR).mkdir()

    def time_point(self, t: int, field_: LabelField) -> Generator[tuple[int, int, str], None, None]:
        """Convert time point ``t``: its grids, then its meshes."""
        for line in field_.notes:
            if line not in self.said:
                self.said.add(line)
                self.info(line)
        field_ = field_.right_handed()
        if self.manifest is None:
            self.manifest, self.first_segments = _manifest(field_, self.options), field_.segments
        present, stream = self._grouped(field_)
        named = self.names.name(present, field_.segments)
        for label in present:
            if label not in self.tracks:
                self.tracks[label] = Track(label, *named[label])
        steps = write_time_point(field_, t, stream, named, self.folder, self.options)
        while True:
            try:
                name = next(steps)
            except StopIteration as stop:
                seen = stop.value
                break
            yield t, self.series.count, f"time point {t}: {name}"
        for label, got in seen.items():
            self.tracks[label].add(t, got)
        if self.options.meshes is not None and present:
            yield t, self.series.count, f"time point {t}: meshes"
            self._meshes(t, field_, [(label, *named[label]) for label in present])

    def _grouped(self, field_: LabelField) -> tuple[list[int], Iterator[LabelVoxels]]:
        """The labels present (of those asked for) and their voxels, largest first in memory,
        as they complete for a chunked field."""
        wanted = self.options.labels
        if isinstance(field_.labels, ChunkedLabels):
            found = survey(field_.labels)
            present = [v for v in found.labels.tolist() if wanted is None or v in wanted]
            if not present:
                return [], iter(())
            return present, group_chunked(field_.labels, found, set(present))
        source = field_.source or self.series.source
        if not self.checked:  # as a 3D field's: the first time point with labels
            check_label_field(field_.labels, source)
        check_run_fits(source, field_.labels, self.peak, wanted)
        groups = list(group_voxels(field_.labels, wanted=wanted))
        self.checked = self.checked or bool(groups)
        groups.sort(key=lambda g: -g.count)
        return [g.label for g in groups], _handed_over(groups)

    def _meshes(self, t: int, field_: LabelField, rows: list) -> None:
        """Time point ``t``'s meshes: ``meshes/atlas_<tttt>.glb``, or one file a structure
        (``meshes/<label>_<name>_<tttt>.<ply|stl|obj>``)."""
        suffix = time_suffix(t)
        glb = f"{Path(COMBINED_GLB).stem}{suffix}.glb"
        written = write_meshes(field_, rows, self.folder, self.options.meshes,  # type: ignore[arg-type]
                               glb_name=glb, suffix=suffix)  # fmt: skip
        for label, mesh in written.items():
            self.tracks[label].meshes[t] = (mesh.file, mesh.triangle_count)

    def finish(self, warn: Callable[[str], None]) -> tuple[Manifest, list[str]]:
        """Fill every structure's gaps with empty grids and write atlas.json."""
        wanted = self.options.labels
        select_labels(sorted(self.tracks), wanted, warn, filtered=True)
        _, warnings = resolve_structures(sorted(self.tracks), self.table, self.first_segments)
        for message in warnings:
            warn(message)
        manifest, count = self.manifest, self.series.count
        assert manifest is not None
        m = manifest.index_to_world
        source = self.series.source.name
        for label in sorted(self.tracks):
            track = self.tracks[label]
            for t in track.missing(count):
                named = (track.name, track.color)
                track.wrote(t, write_empty(self.folder, label, named, t, m, self.options, source))
        manifest.structures = [
            self.tracks[label].structure(structure_file(label, self.tracks[label].name, 0), count)
            for label in sorted(self.tracks)
        ]
        manifest.time_points, manifest.time_unit = self.series.times, "s"
        if self.options.meshes is not None:
            manifest.mesh_format = self.options.meshes.format
            manifest.mesh_smoothing = self.options.meshes.smoothing
        first = self.folder / manifest.structures[0].file
        manifest.vdb_file_version = newest_file_version([first])  # one library wrote them all
        manifest.source_path = str(self.series.source.resolve())
        manifest.source_sha256 = files_sha256(self.series.files)
        write_manifest(manifest, self.folder)
        return manifest, warnings


def _handed_over(groups: list[LabelVoxels]) -> Iterator[LabelVoxels]:
    """The groups in order, each let go once handed over."""
    groups.reverse()
    while groups:
        yield groups.pop()


def _manifest(field_: LabelField, options: ConvertOptions) -> Manifest:
    """The manifest's geometry and settings, from the first time point (right-handed); every
    time point has the same."""
    level_set = HALF_WIDTH if options.level_set else None
    return field_manifest(field_, smooth=options.smooth, half=options.half,
                          level_set_half_width=level_set)  # fmt: skip

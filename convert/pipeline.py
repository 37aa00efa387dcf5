"""The whole conversion: label field + colour table -> output folder, atomically.

Everything is written into a temporary sibling of the output folder, which is renamed into place
only when every grid and the manifest are written: a failure leaves the output as it was.
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from collections import deque
from collections.abc import Callable, Generator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from .colortables import read_color_table
from .errors import ArgumentError, InputError
from .export import write_combined
from .grids import LabelVoxels, density_block, density_grid, group_voxels
from .labelcheck import check_label_field
from .labelfield import LabelField
from .manifest import (
    COMBINED_NAME,
    STRUCTURES_DIR,
    Manifest,
    Structure,
    write_manifest,
)
from .output import atomic_folder, check_output
from .progress import Progress, no_progress
from .readers import read_label_field
from .smoothing import DEFAULT_SMOOTH, check_smooth
from .structures import resolve_structures, safe_name
from .vdb import openvdb

WORKERS = max(1, min(2, os.cpu_count() or 1))  # threads for numpy work (it releases the GIL)


@dataclass
class ConvertOptions:
    """What `label-volumes convert` can be asked for."""

    colors: Path | None = None
    smooth: float = DEFAULT_SMOOTH
    combined: bool = False
    half: bool = False
    labels: set[int] | None = None
    force: bool = False
    #: Skip the intensity-image check (see labelcheck.py); also skipped when labels are chosen.
    treat_as_labels: bool = False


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
        """The one-line closing summary."""
        mb = self.bytes_written / 1e6
        return (
            f"wrote {len(self.manifest.structures)} structures, {self.voxels} voxels, "
            f"{mb:.1f} MB to {self.out} in {self.seconds:.1f} s"
        )


#: The widest label range --labels takes (labels are at most 32-bit; a set of them is built).
MAX_LABEL_RANGE = 1_000_000


def parse_label_list(text: str) -> set[int]:
    """Parse ``1,4,10-20`` into a set of labels; ArgumentError (exit 2) on anything else."""
    if not text.strip():
        raise ArgumentError("--labels: empty list (give labels like 1,4,10-20)")
    labels: set[int] = set()
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if match is None:
            raise ArgumentError(f"--labels: '{part.strip()}' is not a label or a range like 10-20")
        lo = int(match[1])
        hi = int(match[2]) if match[2] else lo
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


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def convert(
    source: str | Path,
    out: str | Path,
    options: ConvertOptions | None = None,
    *,
    progress: Progress = no_progress,
    warn: Callable[[str], None] = lambda message: None,
) -> ConvertResult:
    """Convert a label field into OUT (see manifest.py for the layout) and return a summary."""
    steps = iter_convert(source, out, options, warn=warn)
    while True:
        try:
            done, total, what = next(steps)
        except StopIteration as stop:
            return stop.value
        progress(done, total, what)


def iter_convert(
    source: str | Path,
    out: str | Path,
    options: ConvertOptions | None = None,
    *,
    warn: Callable[[str], None] = lambda message: None,
) -> Generator[tuple[int, int, str], None, ConvertResult]:
    """The conversion as steps: yields (done, total, structure name) after each structure and
    returns the ConvertResult. Closing the generator early (``.close()``, a cancel) removes
    everything it wrote and leaves OUT as it was."""
    options = options or ConvertOptions()
    start = time.perf_counter()
    source, out = Path(source), Path(out)
    check_smooth(options.smooth)
    _check_output_keeps_inputs(out, source, options.colors)
    check_output(out, options.force)  # before the long read: fail fast
    table = read_color_table(options.colors) if options.colors is not None else None
    field_ = read_label_field(source)
    if options.labels is None and not options.treat_as_labels:
        check_label_field(field_.labels, source)  # before the heavy work: fail fast
    field_ = field_.right_handed()
    groups = _select(list(group_voxels(field_.labels)), options.labels, warn)
    structures, warnings = resolve_structures(
        (g.label for g in groups), table, field_.segments or None
    )
    for message in warnings:
        warn(message)
    yield 0, len(groups), "read " + source.name
    # atomic_folder also cleans up on GeneratorExit: a cancelled conversion leaves nothing
    with atomic_folder(out, options.force) as tmp:
        manifest = yield from _write_atlas(field_, groups, structures, tmp, options)
        manifest.source_path = str(source.resolve())
        manifest.source_sha256 = file_sha256(source)
        write_manifest(manifest, tmp)
        size = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
    voxels = sum(s.voxel_count for s in manifest.structures)
    return ConvertResult(out, manifest, voxels, size, time.perf_counter() - start, warnings)


def _check_output_keeps_inputs(out: Path, source: Path, colors: Path | None) -> None:
    """Refuse an output folder that is or holds the label field or the colour table: replacing
    it (``--force``) would delete them."""
    target = out.resolve()
    for what, path in (("label field", source), ("colour table", colors)):
        if path is not None and Path(path).resolve().is_relative_to(target):
            raise ArgumentError(
                f"-o {out}: the output folder holds the {what} {path}, which replacing it would "
                "delete; choose another output folder"
            )


def _select(
    groups: list[LabelVoxels], wanted: set[int] | None, warn: Callable[[str], None]
) -> list[LabelVoxels]:
    if not groups:
        raise InputError("the label field holds only background (every voxel is 0)")
    if wanted is None:
        return groups
    chosen = [g for g in groups if g.label in wanted]
    missing = sorted(wanted - {g.label for g in chosen})
    if not chosen:
        raise InputError("none of the labels asked for with --labels occur in the volume")
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        warn(f"{len(missing)} labels asked for do not occur in the volume: {shown}")
    return chosen


def _write_atlas(
    field_: LabelField,
    groups: list[LabelVoxels],
    structures: dict[int, tuple[str, tuple[float, float, float]]],
    folder: Path,
    options: ConvertOptions,
) -> Generator[tuple[int, int, str], None, Manifest]:
    m = field_.index_to_world()
    (folder / STRUCTURES_DIR).mkdir()
    source_name = field_.source.name if field_.source else ""

    def write(g: LabelVoxels, block) -> tuple[Structure, object]:
        name, color = structures[g.label]
        meta = {
            "label": g.label,
            "structure_name": name,
            "color": tuple(float(c) for c in color),
            "source": source_name,
            "voxel_count": g.count,
        }
        grid = density_grid(block, m, meta, half=options.half)
        rel = f"{STRUCTURES_DIR}/{g.label}_{safe_name(name)}.vdb"
        openvdb().write(str(folder / rel), grids=[grid])
        entry = Structure(g.label, name, [float(c) for c in color], rel, g.count, block.bbox_world)
        return entry, (grid if options.combined else None)

    # Cropping and smoothing (numpy, releases the GIL) run in worker threads, largest structure
    # first; OpenVDB objects are made and freed on this thread only (its bindings crash at exit
    # when a grid crosses threads). A bounded window keeps few blocks in memory at once.
    order = sorted(range(len(groups)), key=lambda n: -groups[n].count)
    results: dict[int, tuple[Structure, object]] = {}
    pending: deque = deque()

    def write_next() -> tuple[int, int, str]:
        n, future = pending.popleft()
        results[n] = write(groups[n], future.result())
        return len(results), len(groups), results[n][0].name

    with ThreadPoolExecutor(WORKERS) as pool:
        for n in order:
            g = groups[n]
            pending.append((n, pool.submit(density_block, g, field_.dims, options.smooth, m)))
            if len(pending) > 2 * WORKERS:
                yield write_next()
        while pending:
            yield write_next()
    entries = [results[n][0] for n in range(len(groups))]
    combined = None
    if options.combined:
        combined = COMBINED_NAME
        write_combined([results[n][1] for n in range(len(groups))], entries, folder / COMBINED_NAME)
    return Manifest(
        source_path="",
        source_sha256="",
        dims=list(field_.dims),
        spacing=[float(s) for s in field_.spacing],
        origin=[float(o) for o in field_.origin],
        direction=_rows(field_.direction),
        space=field_.space,
        index_to_world=_rows(m),
        smooth_sigma_voxels=float(options.smooth),
        half_float=options.half,
        converter_version=__version__,
        structures=entries,
        combined_file=combined,
        file_index_to_world=_rows(
            field_.file_index_to_world if field_.file_index_to_world is not None else m
        ),
        reversed_axis=field_.reversed_axis,
    )


def _rows(matrix) -> list[list[float]]:
    """A matrix as row-major nested lists of Python floats (for JSON)."""
    return [[float(v) for v in row] for row in matrix]

"""Conversion speed and memory on the seed atlas, measured side by side in one run.

    .venv/bin/python benchmarks/convert.py [--repeat 3]

1. The floor: a process that only reads the label field with VTK and counts its labels once.
2. The whole ``label-volumes convert`` command (a separate process, as a user runs it): wall
   time and peak memory (max RSS).
3. Against the naive way (a full-volume mask per label, each written into its own grid), both
   in this process on a 2x-downsampled copy of the atlas to keep the naive run short.

Prints medians and ratios; exits 0 with a message where ../shared is absent.
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import RESULTS, SEED_ATLAS, SEED_COLORS, SEED_SOURCE, missing, repeat_args

ATLAS, SOURCE, COLORS = SEED_ATLAS, SEED_SOURCE, SEED_COLORS
BIN = Path(sys.executable).parent

FLOOR = """
import sys, numpy as np, vtk
from vtk.util.numpy_support import vtk_to_numpy
r = vtk.vtkMetaImageReader(); r.SetFileName(sys.argv[1]); r.Update()
a = vtk_to_numpy(r.GetOutput().GetPointData().GetScalars())
a = a.view(np.uint16)  # int16 labels; chunks keep bincount's int64 copy in cache (0.4 s, not 3.7)
counts = np.zeros(65536, np.int64)
for start in range(0, a.size, 1 << 20):
    counts += np.bincount(a[start : start + (1 << 20)], minlength=65536)
print(int(np.count_nonzero(counts[1:])))
"""


def timed_process(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(peak, before) / 1024


def naive_convert(labels: np.ndarray, m: np.ndarray, out: Path) -> None:
    """The naive way: for every label a full-volume float mask, copied into its own grid."""
    from label_volumes.convert.grids.density import vdb_transform
    from label_volumes.convert.vdb import openvdb

    vdb = openvdb()
    for label in np.unique(labels):
        if label == 0:
            continue
        mask = np.ascontiguousarray(labels == label, dtype=np.float32)
        grid = vdb.FloatGrid()
        grid.copyFromArray(mask, ijk=(0, 0, 0), tolerance=1e-3)
        grid.name = "density"
        grid.transform = vdb_transform(m)
        vdb.write(str(out / f"{label}.vdb"), grids=[grid])


def ours_convert(labels: np.ndarray, m: np.ndarray, out: Path) -> None:
    """Our conversion of the same in-memory array (reading excluded, like the naive one)."""
    from label_volumes.convert import pipeline
    from label_volumes.convert.labelfield import LabelField
    from label_volumes.convert.pipeline import ConvertOptions, iter_convert

    field = LabelField(labels, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), m[:3, :3], "unknown", SOURCE)
    real = pipeline.read_label_field
    pipeline.read_label_field = lambda source: field
    try:
        for _ in iter_convert(SOURCE, out, ConvertOptions(force=True)):
            pass
    finally:
        pipeline.read_label_field = real


def time_command(tmp: Path, repeat: int) -> tuple[list[float], list[float]]:
    """Wall seconds of the floor process and of the whole convert command, ``repeat`` each."""
    floor, ours = [], []
    for _ in range(repeat):
        floor.append(timed_process([sys.executable, "-c", FLOOR, str(SOURCE)])[0])
        wall, _ = timed_process(
            [str(BIN / "label-volumes"), "convert", str(SOURCE), "--colors", str(COLORS),
             "-o", str(tmp / "atlas"), "--force"]
        )  # fmt: skip
        ours.append(wall)
    return floor, ours


def convert_peak_rss_mb(tmp: Path) -> float:
    """Peak memory (MB) of one convert in a process of its own."""
    # Peak memory of one convert on its own (RUSAGE_CHILDREN keeps the maximum of all children).
    code = (
        "import resource, sys; from label_volumes.cli import main; "
        "main(['convert', sys.argv[1], '-o', sys.argv[2], '--force']); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(SOURCE), str(tmp / "mem")],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def time_naive_and_ours(
    small: np.ndarray, tmp: Path, repeat: int
) -> tuple[list[float], list[float]]:
    """Seconds of the naive conversion and of ours on the same in-memory array, alternating;
    stops after the first round where the naive one took over two minutes."""
    m = np.diag([1.0, 1.0, 1.0, 1.0])
    naive_t, ours_t = [], []
    for n in range(repeat):
        for name, fn, times in (("naive", naive_convert, naive_t), ("ours", ours_convert, ours_t)):
            folder = tmp / f"{name}{n}"
            folder.mkdir()
            start = time.perf_counter()
            fn(small, m, folder if name == "naive" else folder / "atlas")
            times.append(time.perf_counter() - start)
        if n == 0 and statistics.median(naive_t) > 120:
            break  # one naive run is enough to show the gap
    return naive_t, ours_t


def print_summary(rows: dict, dims: tuple[int, ...], shape: tuple[int, ...], repeat: int) -> None:
    """The results as lines for the terminal, then as one JSON line."""
    ours_mem = rows["convert_peak_rss_mb"]
    print(f"seed atlas {SOURCE.name}: {dims} voxels, repeat {repeat} (medians)")
    print(f"  floor (VTK read + count labels, own process) {rows['floor_read_and_count_s']:7.2f} s")
    print(f"  label-volumes convert (whole command)        {rows['convert_command_s']:7.2f} s"
          f"   ratio {rows['convert_over_floor']:.2f}x the floor (target <= 2.5x)")  # fmt: skip
    print(f"  peak memory of convert                       {ours_mem:7.0f} MB (target <= 1500)")
    print(
        f"  2x-downsampled {shape}: naive {rows['naive_s']:.2f} s, ours "
        f"{rows['ours_same_array_s']:.2f} s, ratio {rows['naive_over_ours']:.1f}x (target >= 30x)"
    )
    print(json.dumps(rows))


def write_results(rows: dict, repeat: int) -> None:
    """benchmarks/results/convert.md: the table of measurements and targets, and ``rows``."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    table = [
        (
            "floor: VTK read + count labels, own process",
            f"{rows['floor_read_and_count_s']:.2f} s",
            "",
        ),
        (
            "`label-volumes convert` (whole command, 149 structures)",
            f"{rows['convert_command_s']:.2f} s = {rows['convert_over_floor']:.2f}x the floor",
            "<= 2.5x",
        ),
        ("peak memory (max RSS) of convert", f"{rows['convert_peak_rss_mb']:.0f} MB", "<= 1500 MB"),
        ("naive (a full-volume mask per label), 2x-downsampled", f"{rows['naive_s']:.1f} s", ""),
        (
            "ours on the same array",
            f"{rows['ours_same_array_s']:.2f} s = {rows['naive_over_ours']:.0f}x faster",
            ">= 30x",
        ),
    ]
    lines = [
        "# Conversion benchmark: the seed atlas",
        "",
        f"Written by `benchmarks/convert.py --repeat {repeat}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}, 2 CPU cores; medians).",
        "",
        "| measurement | result | target |",
        "| --- | --- | --- |",
        *(f"| {a} | {b} | {c} |" for a, b, c in table),
        "",
        "```json",
        json.dumps(rows, indent=1),
        "```",
    ]
    (RESULTS / "convert.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> int:
    """Measure, print and write benchmarks/results/convert.md (nothing without ../shared)."""
    args = repeat_args(__doc__)
    if missing(SOURCE):
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="lv-bench-"))
    floor, ours = time_command(tmp, args.repeat)
    ours_mem = convert_peak_rss_mb(tmp)

    from label_volumes.convert.readers import read_label_field

    field = read_label_field(SOURCE)
    small = np.asfortranarray(field.labels[::2, ::2, ::2])
    naive_t, ours_t = time_naive_and_ours(small, tmp, args.repeat)
    med = statistics.median
    rows = {
        "floor_read_and_count_s": med(floor),
        "convert_command_s": med(ours),
        "convert_over_floor": med(ours) / med(floor),
        "convert_peak_rss_mb": ours_mem,
        "downsampled_dims": list(small.shape),
        "naive_s": med(naive_t),
        "ours_same_array_s": med(ours_t),
        "naive_over_ours": med(naive_t) / med(ours_t),
        "repeats": args.repeat,
    }
    print_summary(rows, field.dims, tuple(small.shape), args.repeat)
    write_results(rows, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Mesh speed and memory on the seed atlas: the whole command against a floor, side by side.

    .venv/bin/python benchmarks/meshes.py [--repeat 3]

1. The floor: one process that reads the label field with VTK and runs unsmoothed
   ``vtkSurfaceNets3D`` on all labels (every label set explicitly), nothing else; for scale,
   the same with VTK's filters on all cores (the ``STDThread`` backend, as the command uses).
2. The whole ``label-volumes mesh ATLAS --colors TABLE -o x.glb`` command with the default
   smoothing (a separate process, as a user runs it): wall time and peak memory (max RSS).

Medians of ``--repeat`` runs of each, alternated; the ratio's target is at most 3x. Writes
benchmarks/results/meshes.md; exits 0 with a message where ../shared is absent.
"""

from __future__ import annotations

import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import RESULTS, SEED_ATLAS, SEED_COLORS, SEED_SOURCE, missing, repeat_args

ATLAS, SOURCE, COLORS = SEED_ATLAS, SEED_SOURCE, SEED_COLORS
BIN = Path(sys.executable).parent
TARGET_RATIO = 3.0

FLOOR = """
import sys, numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkIOImage import vtkMetaImageReader
from vtkmodules.vtkFiltersCore import vtkSurfaceNets3D
r = vtkMetaImageReader(); r.SetFileName(sys.argv[1]); r.Update()
image = r.GetOutput()
a = nps.vtk_to_numpy(image.GetPointData().GetScalars()).view(np.uint16)  # int16 labels
counts = np.zeros(65536, np.int64)
for start in range(0, a.size, 1 << 20):  # chunked bincount: the labels present, 0.4 s
    counts += np.bincount(a[start : start + (1 << 20)], minlength=65536)
labels = [int(v) for v in np.flatnonzero(counts[1:]) + 1]
nets = vtkSurfaceNets3D(); nets.SetInputData(image)
nets.SetNumberOfLabels(len(labels))
for n, v in enumerate(labels):
    nets.SetLabel(n, float(v))
nets.SetBackgroundLabel(0); nets.SmoothingOff(); nets.SetOutputMeshTypeToQuads(); nets.Update()
print(len(labels), 2 * nets.GetOutput().GetNumberOfCells())
"""


#: VTK's wheels start on the one-thread backend; the command switches to this one.
ALL_CORES = (
    "from vtkmodules.vtkCommonCore import vtkSMPTools\nvtkSMPTools.SetBackend('STDThread')\n"
)


def timed_process(cmd: list[str]) -> tuple[float, str]:
    """Wall seconds and stdout of one child process."""
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{' '.join(cmd[:2])} ... failed ({done.returncode}): {done.stderr}")
    return time.perf_counter() - start, done.stdout.strip()


def peak_of(cmd: list[str]) -> float:
    """Peak RSS (MB) of one run of ``cmd``: a fresh Python parent reports its only child's
    max RSS (``getrusage(RUSAGE_CHILDREN)``)."""
    probe = (
        "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
        "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)"
    )
    out = subprocess.run([sys.executable, "-c", probe, *cmd], check=True, capture_output=True)
    return float(out.stdout)


def stages() -> list[tuple[str, float]]:
    """Seconds of each stage of the command's work, in this process (one run)."""
    from label_volumes.convert.labelfield import present_labels
    from label_volumes.convert.mesh import split as mesh_split
    from label_volumes.convert.mesh import surface_nets
    from label_volumes.convert.mesh.extract import PASS_BAND, Mesh
    from label_volumes.convert.mesh.files import write_glb
    from label_volumes.convert.readers import read_label_field

    out, t = [], time.perf_counter()

    def lap(name: str) -> None:
        nonlocal t
        now = time.perf_counter()
        out.append((name, now - t))
        t = now

    field = read_label_field(SOURCE).right_handed()
    lap("read the label field")
    wanted = [int(v) for v in present_labels(field.labels)]
    lap("labels present")
    points, quads, pairs = surface_nets.label_surfaces(field.labels, wanted)
    lap("vtkSurfaceNets3D, unsmoothed, all cores")
    points = surface_nets.smooth(points, quads, 25, PASS_BAND)
    lap("windowed sinc, 25 iterations, all cores")
    placed = mesh_split.structure_meshes(points, quads, pairs, wanted, field.index_to_world())
    meshes = {k: Mesh(*v) for k, v in placed.items()}
    lap("each structure's faces, world mm vertices, triangles and normals")
    with tempfile.TemporaryDirectory() as tmp:
        write_glb(Path(tmp) / "x.glb", [(k, str(k), (0.5, 0.5, 0.5), v) for k, v in meshes.items()])
        lap("write the .glb")
    return out


def main() -> int:
    args = repeat_args(__doc__)
    if missing(SOURCE):
        return 0
    floor_cmd = [sys.executable, "-c", FLOOR, str(SOURCE)]
    threaded_cmd = [sys.executable, "-c", ALL_CORES + FLOOR, str(SOURCE)]
    floor_times, threaded_times, command_times, info = [], [], [], ""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "x.glb"
        command = [str(BIN / "label-volumes"), "mesh", str(SOURCE), "--colors", str(COLORS),
                   "-o", str(out), "--force"]  # fmt: skip
        for _ in range(args.repeat):
            wall, info = timed_process(floor_cmd)
            floor_times.append(wall)
            threaded_times.append(timed_process(threaded_cmd)[0])
            wall, _ = timed_process(command)
            command_times.append(wall)
        floor_peak = peak_of(floor_cmd)
        command_peak = peak_of(command)
        size_mb = out.stat().st_size / 1e6
    labels, triangles = (int(v) for v in info.split())
    floor, whole = statistics.median(floor_times), statistics.median(command_times)
    ratio = whole / floor
    threaded = statistics.median(threaded_times)
    lines = [
        "# Meshes: seed atlas, whole command against a floor",
        "",
        f"Measured by `benchmarks/meshes.py` (median of {args.repeat}, alternated) on "
        f"{platform.machine()} with {_cores()} cores, Python {platform.python_version()}.",
        f"Seed atlas: {labels} labels; the floor's unsmoothed surface nets give "
        f"{triangles:,} triangles.",
        "",
        "| run | median wall (s) | runs (s) | peak RSS (MB) |",
        "|---|---:|---|---:|",
        f"| floor: read + unsmoothed vtkSurfaceNets3D, all labels set, one process "
        f"| {floor:.2f} | {_runs(floor_times)} | {floor_peak:.0f} |",
        f"| the same floor with VTK's filters on all cores (the command runs them so; for "
        f"scale) | {threaded:.2f} | {_runs(threaded_times)} | |",
        f"| `label-volumes mesh ATLAS --colors T -o x.glb` (default smoothing, whole command) "
        f"| {whole:.2f} | {_runs(command_times)} | {command_peak:.0f} |",
        "",
        f"Ratio: **{ratio:.2f}x** the floor (target <= {TARGET_RATIO:g}x: "
        f"{'met' if ratio <= TARGET_RATIO else 'NOT met'}); {whole / threaded:.2f}x the floor "
        f"on all cores. The .glb: {size_mm(size_mb)}.",
        "",
        "Where the command's time goes (one run of each stage in the benchmark's process):",
        "",
        "| stage | s |",
        "|---|---:|",
        *(f"| {name} | {seconds:.2f} |" for name, seconds in stages()),
        "",
    ]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "meshes.md").write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))
    return 0


def size_mm(mb: float) -> str:
    """A file size for the table."""
    return f"{mb:.0f} MB"


def _runs(times: list[float]) -> str:
    return ", ".join(f"{t:.2f}" for t in times)


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


if __name__ == "__main__":
    sys.exit(main())

"""A label field over time against its time points converted one by one: speed and memory.

    .venv/bin/python benchmarks/series.py [--time-points 50] [--size 256] [--cells 500]

Generates ``--time-points`` 3D NIfTI files (``seg_t<t>.nii.gz``, uint16) of ``--size``^3 voxels
holding ``--cells`` balls (radius 3-5 voxels) that each move along their own direction, up to
one voxel per time point, and the same series as one 4D ``.nii.gz``. Then:

1. time, in this process (after one warm-up conversion; the median of ``--repeat`` runs): the
   series converted from its pattern (``seg_t*.nii.gz``) and from the 4D file, against the sum
   of the time points converted one by one, each into its own folder (target: at most 1.2x);
2. peak memory (VmHWM of a fresh process doing one conversion, imports included, and
   the same less a process that only imports the converter): the series from its pattern and
   from the 4D file against one time point's conversion (target: at most 1.3x).

Prints the figures and ratios; ``--report`` also writes benchmarks/results/series.md. The
defaults are the full size (50 x 256^3, 500 cells: several minutes and ~2 GB of disk on two
cores); check it runs with ``--time-points 10 --size 96 --cells 60``.
"""

from __future__ import annotations

import argparse
import gzip
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import RESULTS, write_report

#: A process that only imports what a conversion imports (the floor of the memory figures).
IMPORTS = "import label_volumes.convert.pipeline, label_volumes.convert.vdb as v; v.openvdb()"


def moving_cells(n: int, count: int, steps: int, seed: int = 0):
    """Yield ``steps`` label volumes [i, j, k] (uint16): ``count`` balls of radius 3-5
    voxels moving at up to one voxel per time point, bouncing off the volume's faces."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(6, n - 6, (count, 3))
    velocity = rng.normal(size=(count, 3))
    velocity /= np.maximum(np.abs(velocity).max(axis=1, keepdims=True), 1e-9)  # <= 1 voxel
    radii = rng.uniform(3.0, 5.0, count)
    offsets = np.stack(np.meshgrid(*[np.arange(-5, 6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    for _ in range(steps):
        labels = np.zeros((n, n, n), np.uint16)
        for label, (centre, radius) in enumerate(zip(centres, radii, strict=True), start=1):
            pts = np.rint(centre).astype(int) + offsets
            keep = ((pts - centre) ** 2).sum(1) <= radius**2
            pts = pts[keep & np.all((pts >= 0) & (pts < n), axis=1)]
            labels[pts[:, 0], pts[:, 1], pts[:, 2]] = label
        yield labels
        centres = centres + velocity
        bounce = (centres < 5) | (centres > n - 6)
        velocity[bounce] *= -1


def write_inputs(work: Path, n: int, count: int, steps: int) -> tuple[list[Path], Path]:
    """The 3D files and the 4D file, both written a volume at a time (nibabel's header, then
    each volume's bytes appended to the gzip stream: the 4D array is never whole)."""
    import nibabel as nib

    hdr = nib.Nifti1Header()
    hdr.set_data_shape((n, n, n, steps))
    hdr.set_data_dtype(np.uint16)
    hdr.set_sform(np.eye(4), code=1)
    hdr.set_xyzt_units("mm", "sec")
    hdr["pixdim"][4], hdr["vox_offset"] = 1.0, 352
    files, four = [], work / "series_4d.nii.gz"
    with gzip.open(four, "wb", compresslevel=1) as f:
        hdr.write_to(f)
        f.write(b"\0" * (352 - 348))  # no extensions
        for t, labels in enumerate(moving_cells(n, count, steps)):
            files.append(work / f"seg_t{t}.nii.gz")
            nib.save(nib.Nifti1Image(labels, np.eye(4)), str(files[-1]))
            f.write(labels.tobytes(order="F"))
    return files, four


def convert_seconds(source, out: Path) -> float:
    """Wall seconds of one conversion in this process."""
    from label_volumes.convert.pipeline import convert

    start = time.perf_counter()
    convert(source, out)
    return time.perf_counter() - start


def peak_mb(code: str) -> float:
    """Peak resident memory (MB, Linux's VmHWM) of a fresh Python process running ``code``."""
    # VmHWM: this process's own high-water mark (ru_maxrss would also count the parent's
    # memory, which a child shares until it execs)
    peak = "next(x for x in open('/proc/self/status') if x.startswith('VmHWM')).split()[1]"
    script = f"{code}\nprint('PEAK', {peak})"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    line = next(x for x in done.stdout.splitlines() if x.startswith("PEAK"))
    return int(line.split()[1]) / 1024


def converting(source: Path, out: Path) -> str:
    """The code of a process converting ``source`` into ``out``."""
    return (
        "from label_volumes.convert.pipeline import convert\n"
        f"convert({str(source)!r}, {str(out)!r})"
    )


def measure(args: argparse.Namespace, work: Path) -> dict:
    start = time.perf_counter()
    files, four = write_inputs(work, args.size, args.cells, args.time_points)
    print(f"inputs: {len(files)} files of {args.size}^3, {args.cells} cells, "
          f"{time.perf_counter() - start:.1f} s")  # fmt: skip
    pattern = work / "seg_t*.nii.gz"
    convert_seconds(files[0], work / "warm")
    shutil.rmtree(work / "warm")
    runs = []  # (sum of the singles, the series from its files, from the 4D file) per repeat
    for _ in range(args.repeat):
        singles = [convert_seconds(f, work / f"one_{t}") for t, f in enumerate(files)]
        runs.append((sum(singles), convert_seconds(pattern, work / "series"),
                     convert_seconds(four, work / "series_4d")))  # fmt: skip
        for p in [*work.glob("one_*"), work / "series", work / "series_4d"]:
            shutil.rmtree(p)
    singles_sum, series, series_4d = (float(np.median(r)) for r in zip(*runs, strict=True))
    floor = peak_mb(IMPORTS)
    one = peak_mb(converting(files[0], work / "m_one"))
    many = peak_mb(converting(pattern, work / "m_series"))
    movie = render_movie(work / "m_series", work, args) if args.movie else None
    many_4d = peak_mb(converting(four, work / "m_series_4d"))
    return {
        "time_points": args.time_points, "size": args.size, "cells": args.cells,
        "repeat": args.repeat,
        "seconds": {"singles_sum": singles_sum, "series_files": series, "series_4d": series_4d,
                    "runs": runs},
        "peak_mb": {"imports": floor, "one_time_point": one, "series_files": many,
                    "series_4d": many_4d},
        "movie": movie,
    }  # fmt: skip


def render_movie(atlas: Path, work: Path, args: argparse.Namespace) -> dict:
    """The converted series rendered as a movie, a frame per time point, at ``--movie-size``
    px with ``--workers 2`` (a whole command); its first frame kept for the README."""
    cli = Path(sys.executable).parent / "label-volumes"
    size = str(args.movie_size)
    cmd = [str(cli), "render", str(atlas), "-o", str(work / "movie" / "f_{frame:03d}.png"),
           "--size", size, size, "--movie", str(work / "cells.mp4"), "--workers", "2"]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    frames = sorted((work / "movie").glob("f_*.png"))
    RESULTS.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(frames[0], RESULTS / "series_first_frame.png")
    return {"frames": len(frames), "size": args.movie_size, "workers": 2, "seconds": seconds,
            "movie_bytes": (work / "cells.mp4").stat().st_size}  # fmt: skip


def report(d: dict) -> list[str]:
    s, m = d["seconds"], d["peak_mb"]
    floor = m["imports"]

    def above(x: float) -> float:
        return (x - floor) / max(m["one_time_point"] - floor, 1e-9)

    return [
        f"# A series of {d['time_points']} time points of {d['size']}^3, {d['cells']} moving cells",
        "",
        f"- time (median of {d['repeat']}): {d['time_points']} single conversions "
        f"{s['singles_sum']:.1f} s; the series from its files {s['series_files']:.1f} s "
        f"({s['series_files'] / s['singles_sum']:.2f}x), from the 4D NIfTI "
        f"{s['series_4d']:.1f} s ({s['series_4d'] / s['singles_sum']:.2f}x); target <= 1.2x",
        f"- peak memory (VmHWM, imports included: {floor:.0f} MB alone): one time point "
        f"{m['one_time_point']:.0f} MB; the series from its files {m['series_files']:.0f} MB "
        f"({m['series_files'] / m['one_time_point']:.2f}x; {above(m['series_files']):.2f}x above "
        f"the imports), from the 4D NIfTI {m['series_4d']:.0f} MB "
        f"({m['series_4d'] / m['one_time_point']:.2f}x; {above(m['series_4d']):.2f}x above the "
        "imports); target <= 1.3x",
        *(
            [f"- the {d['movie']['frames']}-frame movie at {d['movie']['size']} px with "
             f"`--workers 2` (a frame per time point, the whole command): "
             f"{d['movie']['seconds']:.1f} s, {d['movie']['seconds'] / d['movie']['frames']:.2f} "
             "s a frame"]
            if d.get("movie") else []
        ),
    ]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-points", type=int, default=50)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--cells", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=1, help="timed runs (median; default 1)")
    parser.add_argument("--work", type=Path, help="folder for the inputs and outputs (temporary)")
    parser.add_argument("--report", action="store_true", help="write benchmarks/results/series.md")
    parser.add_argument("--movie", action="store_true", help="also render the series' movie")
    parser.add_argument("--movie-size", type=int, default=256, help="its frames' size (px)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=args.work) as tmp:
        data = measure(args, Path(tmp))
    lines = report(data)
    print("\n".join(lines))
    print(json.dumps(data, indent=1))
    if args.report:
        print(f"wrote {write_report('series.md', lines, data)}")


if __name__ == "__main__":
    main()

"""Farm benchmark: a 24-frame turntable of the sample, serial vs --workers 2 vs Dask.

Run from the repository root (a script, not a test)::

    .venv/bin/python benchmarks/farm.py [--frames 24] [--size 256] [--preset final] [--repeat 2]

Writes ``benchmarks/results/farm.md``. Everything runs as ``label-volumes render`` commands in
fresh processes, one after the other, each into its own empty folder (nothing is skipped), the
sample converted into a private cache first so no run pays for the conversion:

a. the turntable serially (one process, one bpy), with ``--workers 2`` (two processes, half
   the frames each) and with ``--dask local:2`` (a LocalCluster of 2 worker processes, made
   and closed by the command; tasks of ``--task-frames`` frames, default about 2 tasks per
   worker, each task a new process with its own bpy): wall time of the whole command, the
   median of `--repeat` runs taken in turn (this machine is shared: a busy spell then hits
   every way alike);
b. the fixed cost of one process or task: ``python -c "import bpy"`` (process start and bpy
   import), the whole command for 1 frame and for all frames serially (so the per-frame
   render time is their difference over the frames - 1 and the fixed cost the rest), and one
   Dask task of 1 frame (``farm.render_task`` called directly: process start, bpy import,
   factory reset, atlas load and scene build, one render).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample_labels.mha"
COLORS = ROOT / "data" / "sample_colors.txt"
RESULTS = ROOT / "benchmarks" / "results" / "farm.md"


def scene_text(frames: int, size: int, preset: str) -> str:
    """The turntable as a scene file."""
    return (
        f'source = "{SAMPLE}"\ncolors = "{COLORS}"\nsize = [{size}, {size}]\n'
        f'preset = "{preset}"\n[[render]]\noutput = "turn_{{frame:03d}}.png"\n'
        f"turntable = {frames}\n"
    )


def timed(cmd: list[str], env: dict[str, str]) -> float:
    """Wall time of a command that must succeed."""
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{proc.stderr}")
    return seconds


def render_command(folder: Path, text: str, *options: str) -> list[str]:
    """``label-volumes render --scene`` of ``text`` written into ``folder``."""
    folder.mkdir(parents=True)
    scene = folder / "scene.toml"
    scene.write_text(text)
    return [sys.executable, "-m", "label_volumes", "render", "--scene", str(scene), *options]


def one_task(folder: Path, text: str, env: dict[str, str]) -> float:
    """Wall time of one Dask task of one frame, called directly in a fresh Python."""
    folder.mkdir(parents=True)
    (folder / "scene.toml").write_text(text)
    code = (
        "import sys, time\nfrom pathlib import Path\n"
        "from label_volumes.addon.render.dask_farm import render_task\n"
        "from label_volumes.addon.plan.frames import batch_frames\n"
        "from label_volumes.addon.render.cli import add_render_parser, jobs_from_args\n"
        "import argparse\np = argparse.ArgumentParser()\nadd_render_parser(p.add_subparsers())\n"
        f"args = p.parse_args(['render', '--scene', {str(folder / 'scene.toml')!r}])\n"
        "frames = batch_frames(jobs_from_args(args))[:1]\n"
        "t = time.perf_counter()\nrender_task(frames)\nprint(time.perf_counter() - t)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        sys.exit(f"task failed:\n{proc.stderr}")
    return float(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    """Run the measurements and write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--preset", default="final")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each way, interleaved")
    a = ap.parse_args()
    load_before = os.getloadavg()[0]
    work = Path(tempfile.mkdtemp(prefix="lv-farm-bench."))
    env = {**os.environ, "LABEL_VOLUMES_CACHE": str(work / "cache")}
    text = scene_text(a.frames, a.size, a.preset)
    # the conversion, once, outside every measurement
    timed(render_command(work / "warm", scene_text(1, 32, "draft")), env)
    runs = {
        "serial (1 process)": (),
        "--workers 2": ("--workers", "2"),
        "--dask local:2": ("--dask", "local:2"),
    }
    times: dict[str, list[float]] = {name: [] for name in runs}
    for n in range(a.repeat):  # interleaved, so that a busy spell hits every way alike
        for name, options in runs.items():
            folder = work / f"{name.replace(' ', '_')}.{n}"
            seconds = timed(render_command(folder, text, *options), env)
            times[name].append(seconds)
            print(f"{name}: {seconds:.1f} s", flush=True)
    rows = [(name, statistics.median(s)) for name, s in times.items()]
    imports = [
        timed([sys.executable, "-c", "import bpy"], env) for _ in range(3)
    ]  # process start + bpy import
    single = timed(render_command(work / "single", scene_text(1, a.size, a.preset)), env)
    task = one_task(work / "task", scene_text(1, a.size, a.preset), env)
    serial = rows[0][1]
    per_frame = (serial - single) / (a.frames - 1)
    fixed = single - per_frame
    lines = [
        f"# Farm benchmark: {a.frames}-frame turntable of the sample, {a.size} px, "
        f"--preset {a.preset}",
        "",
        f"{os.cpu_count()} CPU cores; bpy {_bpy_version(env)}; times are wall times of whole "
        "commands (process start, bpy import, atlas load, renders, no conversion), median of "
        f"{a.repeat} interleaved runs; 1-minute load average {load_before:.1f} before, "
        f"{os.getloadavg()[0]:.1f} after (other work on the machine).",
        "",
        "| run | wall time | per frame | vs serial | runs |",
        "| --- | ---: | ---: | ---: | --- |",
        *(
            f"| {name} | {s:.1f} s | {s / a.frames:.2f} s | {serial / s:.2f}x | "
            + ", ".join(f"{x:.1f}" for x in times[name])
            + " s |"
            for name, s in rows
        ),
        "",
        "| fixed cost | time |",
        "| --- | ---: |",
        f"| process start + `import bpy` (median of 3) | {statistics.median(imports):.2f} s |",
        f"| whole command, 1 frame | {single:.2f} s |",
        f"| render time per further frame (serial, (all - 1 frame) / {a.frames - 1}) "
        f"| {per_frame:.2f} s |",
        f"| fixed cost of a command (1 frame - per frame) | {fixed:.2f} s |",
        f"| one Dask task of 1 frame (new process, bpy, scene build, render) | {task:.2f} s |",
        f"| so the overhead of a 1-frame task is about | {task - per_frame:.2f} s |",
    ]
    RESULTS.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print(f"\nwritten: {RESULTS}")


def _bpy_version(env: dict[str, str]) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", "import bpy; print(bpy.app.version_string)"],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    return proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "?"


if __name__ == "__main__":
    main()

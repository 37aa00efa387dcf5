"""Render speed against VTK's CPU ray caster, stage by stage, and a turntable's frames.

    .venv/bin/python benchmarks/speed.py [--repeat N] [--size 800]

All measured side by side in one run, each a whole process (start to exit), the label field
already converted (the cache warm), on the seed's scene (its camera and clip plane, opacity
0.25 per 1 mm, emission, white):

- VTK: the seed's own pipeline (its transfer functions, vtkFixedPointVolumeRayCastMapper,
  offscreen), read, render and PNG written; and the same without its gradient opacity
  (which costs VTK a gradient pass over the volume);
- ours: ``label-volumes render ... --preset final`` (one combined volume: what renders now);
- ours as one volume object per structure (what rendered before the combined volume), the
  same scene in a process of this script's own (``--worker objects``);
- the stages of one render of ours (process start and bpy import, atlas load and scene
  build, the combined grids, Cycles' render and the file written);
- a 24-frame turntable at 400 px in one process: each frame's render time.

Medians of ``--repeat`` runs. Writes benchmarks/results/speed.md.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import RESULTS, SEED_COLORS, SEED_SOURCE, missing, write_report

PY = sys.executable
CLI = str(Path(PY).with_name("label-volumes"))
SEED_CAMERA = {"camera_position": [-256.0, -256.0, 512.0], "camera_focal_point": [0.0, 0.0, 255.0],
               "camera_view_up": [0.46, -0.80, -0.38], "camera_view_angle": 30.0,
               "clip_plane": [[0.25, 0.25, 255.25, 0.0, 0.0, -1.0]], "unit_distance": 1.0,
               "opacity": 0.25}  # fmt: skip
VTK_SCRIPT = """
import sys, vtk
src, colors, out, size = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
vtk.vtkObject.GlobalWarningDisplayOff()
reader = vtk.vtkMetaImageReader(); reader.SetFileName(src)
ctf = vtk.vtkColorTransferFunction()
otf, gof = vtk.vtkPiecewiseFunction(), vtk.vtkPiecewiseFunction()
otf.AddPoint(0, 0.0)
for line in open(colors):
    p = line.strip().split(",")
    if len(p) >= 5:
        ctf.AddRGBPoint(int(p[0]), *(int(v) / 255.0 for v in p[2:5]))
        if int(p[0]) > 0:
            otf.AddPoint(int(p[0]), 0.25)
for x, y in ((1, 0.0), (5, 0.1), (100, 1.0)):
    gof.AddPoint(x, y)
prop = vtk.vtkVolumeProperty(); prop.SetColor(ctf); prop.SetScalarOpacity(otf)
if sys.argv[5:] != ["no-gradient"]:
    prop.SetGradientOpacity(gof)
prop.ShadeOff(); prop.SetInterpolationTypeToLinear()
mapper = vtk.vtkFixedPointVolumeRayCastMapper(); mapper.SetInputConnection(reader.GetOutputPort())
plane = vtk.vtkPlane(); plane.SetOrigin(0.25, 0.25, 255.25); plane.SetNormal(0, 0, -1)
mapper.AddClippingPlane(plane)
volume = vtk.vtkVolume(); volume.SetMapper(mapper); volume.SetProperty(prop)
ren = vtk.vtkRenderer(); ren.AddVolume(volume); ren.SetBackground(1, 1, 1)
cam = ren.GetActiveCamera(); cam.SetPosition(-256, -256, 512); cam.SetFocalPoint(0, 0, 255)
cam.SetViewAngle(30); cam.SetViewUp(0.46, -0.80, -0.38)
win = vtk.vtkRenderWindow(); win.SetOffScreenRendering(1); win.AddRenderer(ren)
win.SetSize(size, size); win.Render()
grab = vtk.vtkWindowToImageFilter(); grab.SetInput(win)
png = vtk.vtkPNGWriter(); png.SetFileName(out); png.SetInputConnection(grab.GetOutputPort())
png.Write()
"""


def timed(cmd: list[str], env: dict | None = None) -> float:
    """Wall time of a whole process (its output discarded; a failure raises)."""
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def worker(mode: str, size: int, out: Path, shading: str = "emission") -> None:
    """One render of the seed scene in this process, printing its stages as JSON on stdout:
    ``objects`` as one volume object per structure, ``combined`` as ``render`` does;
    ``turntable``: 24 frames at ``size`` px, each frame's time."""
    stages = {"bpy_import": time.perf_counter()}
    import bpy

    from label_volumes.addon.plan.frames import batch_frames
    from label_volumes.addon.plan.values import job_from_values
    from label_volumes.addon.render.frame_loop import render_frames
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.render.still import render_still
    from label_volumes.addon.scene.build import job_camera, place_camera
    from label_volumes.addon.scene.combined import volume as combined

    stages["bpy_import"] = time.perf_counter() - stages["bpy_import"]
    values = {"source": str(SEED_SOURCE), "colors": str(SEED_COLORS), "output": str(out),
              "size": [size, size], "preset": "final", "shading": shading,
              **SEED_CAMERA}  # fmt: skip
    if mode == "turntable":
        values.update(turntable=24, output=str(out.with_name("turn_{frame:02d}.png")))
        del values["camera_position"], values["camera_focal_point"], values["camera_view_up"]
        job = job_from_values(values, out.parent, "benchmark")
        times: dict[int, float] = {}

        def on_frame(frame, what: str) -> None:
            now = time.perf_counter()
            times[frame.frame] = now - times.get(frame.frame, now) if what == "done" else now

        render_frames(batch_frames([job]), on_frame=on_frame, skip_done=False)
        print(json.dumps({"frames": [times[n] for n in sorted(times)]}))
        return
    job = job_from_values(values, out.parent, "benchmark")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.data.scenes[0]
    start = time.perf_counter()
    atlas = build_scene(job, scene, {})  # load, looks, clips, settings and the combined grids
    place_camera(scene, atlas, job_camera(atlas, job))
    stages["scene"] = time.perf_counter() - start
    if mode == "objects":
        combined.use_objects(atlas.root)
    events: list[tuple[float, str]] = []  # Cycles' status lines as they come

    def on_stats(stats, *_) -> None:
        events.append((time.perf_counter(), str(stats)))

    bpy.app.handlers.render_stats.append(on_stats)
    start = time.perf_counter()
    render_still(scene, out)
    end = time.perf_counter()
    stages["render_and_save"] = end - start
    stages.update(cycles_stages(start, end, events))
    print(json.dumps(stages))


#: Cycles' phases by the words of its status lines, in the order they come.
PHASES = (("sync", ("Synchroniz",)), ("images_volumes", ("Updating Images", "Loading",
          "Updating Volume", "Updating Device", "Updating Shaders", "Updating Lights")),
          ("bvh", ("BVH",)), ("sampling", ("Sample", "Rendering", "Path Tracing")),
          ("denoising", ("Denois",)))  # fmt: skip


def cycles_stages(start: float, end: float, events: list[tuple[float, str]]) -> dict:
    """Seconds per Cycles phase (``cycles_*``: from a phase's first status line to the next
    phase's) within one render, the rest (before the first, after the last: the scene's
    evaluation, the file written) as ``cycles_other``."""
    marks: list[tuple[float, str]] = []
    for t, text in events:
        name = next((n for n, words in PHASES if any(w in text for w in words)), None)
        if name is not None and (not marks or marks[-1][1] != name):
            marks.append((t, name))
    out: dict[str, float] = {}
    for (t, name), nxt in zip(marks, [*marks[1:], (end, "")], strict=True):
        out[f"cycles_{name}"] = out.get(f"cycles_{name}", 0.0) + nxt[0] - t
    out["cycles_other"] = (end - start) - sum(out.values())
    return out


def stages_of(mode: str, size: int, work: Path, env: dict) -> tuple[float, dict]:
    """(whole process time, stages) of a worker run."""
    cmd = [PY, __file__, "--worker", mode, "--size", str(size), "--out", str(work / "w.png")]
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    whole = time.perf_counter() - start
    return whole, json.loads(done.stdout.strip().splitlines()[-1])


def measure(args: argparse.Namespace, work: Path) -> dict:
    """Every figure of the module docstring."""
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(work / "cache"))
    ours = [CLI, "render", str(SEED_SOURCE), "--colors", str(SEED_COLORS), "-o",
            str(work / "ours.png"), "--size", str(args.size), str(args.size), "--preset", "final",
            "--camera-position", "-256", "-256", "512", "--camera-focal-point", "0", "0", "255",
            "--camera-view-up", "0.46", "-0.80", "-0.38", "--camera-view-angle", "30",
            "--clip-plane", "0.25", "0.25", "255.25", "0", "0", "-1",
            "--unit-distance", "1"]  # fmt: skip
    timed(ours, env)  # converts into the cache and builds the combined grids: not measured
    script = work / "vtk_seed.py"
    script.write_text(VTK_SCRIPT)
    vtk_cmd = [PY, str(script), str(SEED_SOURCE), str(SEED_COLORS), str(work / "vtk.png"),
               str(args.size)]  # fmt: skip
    runs: dict[str, list[float]] = {"vtk": [], "vtk_no_gradient": [], "ours": [], "objects": []}
    stages: dict[str, dict] = {}
    for _ in range(args.repeat):  # interleaved, so that load changes hit every kind alike
        runs["vtk"].append(timed(vtk_cmd))
        runs["vtk_no_gradient"].append(timed([*vtk_cmd, "no-gradient"]))
        runs["ours"].append(timed(ours, env))
        whole, stages["objects"] = stages_of("objects", args.size, work, env)
        runs["objects"].append(whole)
    _, stages["combined"] = stages_of("combined", args.size, work, env)
    _, turn = stages_of("turntable", 400, work, env)
    med = {k: statistics.median(v) for k, v in runs.items()}
    return {"runs": runs, "median": med, "stages": stages, "turntable_400px": turn["frames"],
            "ours_over_vtk": med["ours"] / med["vtk"],
            "ours_over_vtk_no_gradient": med["ours"] / med["vtk_no_gradient"],
            "objects_over_vtk": med["objects"] / med["vtk"],
            "objects_over_ours": med["objects"] / med["ours"]}  # fmt: skip


def report(data: dict, size: int, load: float) -> list[str]:
    """The results file's lines."""
    m, s, frames = data["median"], data["stages"], data["turntable_400px"]
    later = frames[1:]
    return [
        "# Render speed (benchmarks/speed.py)",
        "",
        f"Load average at the start: {load:.2f} (2 cores). Seed scene, {size} px, whole processes,",
        "cache warm, medians of the runs below.",
        "",
        "| | time | ratio to VTK |",
        "| --- | --- | --- |",
        f"| VTK CPU ray caster (the seed's pipeline) | {m['vtk']:.2f} s | 1 |",
        f"| VTK, the same without the seed's gradient opacity | {m['vtk_no_gradient']:.2f} s | |",
        f"| ours, one combined volume (`label-volumes render`, now) | {m['ours']:.2f} s "
        f"| {data['ours_over_vtk']:.2f}x ({data['ours_over_vtk_no_gradient']:.2f}x the one "
        "without gradient opacity) |",
        f"| ours, one volume object per structure (before) | {m['objects']:.2f} s "
        f"| {data['objects_over_vtk']:.2f}x ({data['objects_over_ours']:.2f}x ours) |",
        "",
        "Stages of one render (s): "
        + "; ".join(f"{k}: " + ", ".join(f"{a} {b:.2f}" for a, b in v.items())
                    for k, v in s.items()),
        "",
        f"24-frame turntable, 400 px, one process: first frame {frames[0]:.2f} s, later frames "
        f"median {statistics.median(later):.2f} s (max {max(later):.2f} s).",
    ]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument(
        "--worker", choices=("objects", "combined", "turntable"), help=argparse.SUPPRESS
    )
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--shading", default="emission", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker, args.size, args.out, args.shading)
        return
    if missing(SEED_SOURCE):
        return
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="lv-speed-") as tmp:
        data = measure(args, Path(tmp))
    lines = report(data, args.size, load)
    path = write_report("speed.md", lines, {"load_average_1min": load, **data})
    print("\n".join(lines))
    print(f"written: {path.relative_to(RESULTS.parent.parent)}")


if __name__ == "__main__":
    main()

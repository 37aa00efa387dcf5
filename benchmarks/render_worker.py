"""The measurement process of the render benchmark (benchmarks/render.py).

``run_worker`` starts a fresh Python running ``render.py --worker SPEC``; there ``worker``
builds the seed scene once and renders it (or times scene builds) as the JSON spec says,
printing one ``RESULT {...}`` line per measurement (``emit``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from common import ROOT

PY = sys.executable
#: The benchmark's entry point, whose ``--worker`` option runs ``worker`` in a new process.
SCRIPT = Path(__file__).with_name("render.py")
#: The many-sample reference: biased ray marching, 4x finer than ``final``, no denoising.
REF_SETTINGS = {"volume_biased": True, "volume_step_rate": 0.25, "volume_max_steps": 4096,
                "use_denoising": False, "samples": 16}  # fmt: skip


def worker(spec: dict) -> None:
    """Runs in a fresh process: build the seed scene once, then render or time builds."""
    import bpy

    from label_volumes.addon.plan.jobs import RenderJob, RenderSettings
    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.render.still import render_still
    from label_volumes.addon.scene.build import job_camera, place_camera

    size = int(spec.get("size", 200))
    job = RenderJob(
        source=Path(spec["atlas"]), output=Path("/nonexistent.png"), size=(size, size),
        preset="final", clip_planes=[(0.25, 0.25, 255.25, 0.0, 0.0, -1.0)],
        camera_position=(-256.0, -256.0, 512.0), camera_focal_point=(0.0, 0.0, 255.0),
        camera_view_up=(0.46, -0.80, -0.38), camera_view_angle=30.0, unit_distance=1.0,
    )  # fmt: skip

    def build():
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.data.scenes[0]
        t = time.perf_counter()
        atlas = build_scene(job, scene, {})
        place_camera(scene, atlas, job_camera(atlas, job))
        return scene, atlas, time.perf_counter() - t

    if spec.get("build_repeats"):
        times = []
        for _ in range(int(spec["build_repeats"])):
            scene, atlas, dt = build()
            times.append(dt)
        emit({"build_times": times, "structures": len(atlas.structures)})
        return

    scene, atlas, dt = build()
    if spec.get("subset"):
        keep = set(spec["subset"])
        for label, obj in atlas.structures.items():
            obj.hide_render = label not in keep
    cy = scene.cycles
    base = {k: getattr(cy, k) for k in ("samples", "volume_biased", "volume_step_rate",
                                        "volume_max_steps", "use_denoising", "seed")}  # fmt: skip
    rna = cy.bl_rna.properties
    defaults = {k: rna[k].default for k in ("volume_biased", "volume_step_rate",
                                            "volume_max_steps")}  # fmt: skip
    for r in spec["renders"]:
        settings = dict(base)
        if r.get("preset"):
            from label_volumes.addon.render.settings import configure_render

            p = configure_render(scene, RenderSettings(preset=r["preset"], size=(size, size)))
            settings = {"samples": p.samples, "volume_biased": True,
                        "volume_step_rate": p.volume_step_rate,
                        "volume_max_steps": p.volume_max_steps,
                        "use_denoising": cy.use_denoising, "seed": 0}  # fmt: skip
        if r.get("blender_default_volume"):
            settings.update(defaults)
        settings.update(r.get("settings", {}))
        for k, v in settings.items():
            setattr(cy, k, v)
        scene.render.image_settings.color_depth = str(r.get("depth", 8))
        emit({"starting": r["name"], "unix": time.time()})
        t = time.perf_counter()
        render_still(scene, Path(r["path"]))
        emit({"name": r["name"], "time": time.perf_counter() - t, "settings": settings})


def emit(obj: dict) -> None:
    """Print one result line for run_worker to collect."""
    print("RESULT " + json.dumps(obj), flush=True)


def run_worker(spec: dict, timeout: float | None = None) -> tuple[list[dict], bool]:
    """Run the worker in a new process; returns its results and whether it finished in time."""
    proc = subprocess.Popen(
        [PY, str(SCRIPT), "--worker", json.dumps(spec)], stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, text=True, start_new_session=True, cwd=ROOT,
    )  # fmt: skip
    try:
        out, _ = proc.communicate(timeout=timeout)
        finished = True
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, _ = proc.communicate()
        finished = False
    results = [json.loads(line[7:]) for line in out.splitlines() if line.startswith("RESULT ")]
    if not finished:
        started = [r["unix"] for r in results if "starting" in r]
        if started:  # how long the unfinished render itself ran
            results.append({"unfinished_render_seconds": time.time() - started[-1]})
    results = [r for r in results if "starting" not in r]
    if finished and proc.returncode != 0:
        raise RuntimeError(f"worker failed ({proc.returncode}) for {spec}")
    return results, finished

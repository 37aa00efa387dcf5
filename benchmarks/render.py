"""Render benchmark on the seed scene: whole command, scene build, and speed/error comparison.

Run from the repository root (a script, not a test)::

    .venv/bin/python benchmarks/render.py [--default-budget S] [--subset-budget S] [--quick]

It needs the seed in ``../shared/seed`` (skips with a message where it is absent) and writes
``benchmarks/results/render.md`` (the summary table), ``seed_side_by_side.png`` (our 800 px
``final`` render | the seed's ``4-gpu-raycast-clipped.png``) and ``speed_error.png`` (the
comparison images). Everything heavy runs in subprocesses (one fresh Python per measurement
group), one after the other, so measurements do not share caches or compete for the two cores.

What it measures, in one run:

a. ``label-volumes render`` of the seed scene at 800 x 800 ``--preset final`` from the label
   field with an empty cache (conversion included), and again with the cache warm: wall time of
   the whole command (median of 2 runs each).
b. Scene build for the 149 structures (load atlas + looks + clip + camera, no render): median
   of 5 builds, each in a factory-fresh scene, in one process.
c. Speed and error against one many-sample reference of the same scene, RMSE in 8-bit sRGB
   levels over the whole image (and inside the silhouette):

   * the reference: biased ray marching at step rate 0.25 (4x finer than ``final``, max
     steps 4096), 2 x 16 samples with different seeds averaged, box filter, 16-bit PNG; its
     own noise is estimated as RMSE(half A, half B) / 2;
   * ours: the ``final`` and ``draft`` presets (8-bit PNG, what users get);
   * Blender's default volume settings (``volume_biased`` False: unbiased null scattering;
     step rate and max steps at their RNA defaults), everything else as in ``final``. On
     the full 149-structure scene Cycles spends about 6 s *per volume object* preparing
     unbiased rendering before the first sample, whatever the resolution, so it gets a time
     budget (``--default-budget``); if it has written no image by then, the time it needs to
     reach our error is reported as a lower bound (> budget).
   * the same comparison on a 4-structure part of the scene (right hemisphere white matter,
     right cerebellar cortex, corpus callosum, right superior frontal gyrus; same camera,
     clip and looks) where the default is tractable: its sample count is raised (1, 4, 16,
     ...) until its RMSE is at or below ours or the budget is spent; the sample count at
     equal RMSE is interpolated (extrapolated if needed) in log(spp)-log(RMSE) and its time
     linearly in spp between the two renders around it.

   Comparisons run at 200 x 200 (``--size``): the default cannot render at 800 px in any
   reasonable time here, and the error ranking does not depend on the size.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SEED = SHARED / "seed"
ATLAS_DIR = SEED / "nac_brain_atlas"
LABELS = ATLAS_DIR / "brain_segmentation.mha"
COLORS = ATLAS_DIR / "colorfile.txt"
REFERENCE_PNG = SEED / "reference" / "4-gpu-raycast-clipped.png"
RESULTS = ROOT / "benchmarks" / "results"
PY = sys.executable
CLI = str(Path(PY).with_name("label-volumes"))

SEED_VIEW = [
    "--camera-position", "-256", "-256", "512",
    "--camera-focal-point", "0", "0", "255",
    "--camera-view-up", "0.46", "-0.80", "-0.38",
    "--camera-view-angle", "30",
    "--clip-plane", "0.25", "0.25", "255.25", "0", "0", "-1",
]  # fmt: skip
SUBSET = [19, 23, 144, 133]
REF_SETTINGS = {"volume_biased": True, "volume_step_rate": 0.25, "volume_max_steps": 4096,
                "use_denoising": False, "samples": 16}  # fmt: skip
WHITE_THRESHOLD = 250  # a pixel is "brain" when some channel is below this (white background)


# ----------------------------------------------------------------------------- PNG I/O (VTK)


def read_png(path: Path) -> np.ndarray:
    """RGB as float64 in 8-bit levels (16-bit PNGs scaled), row 0 at the top."""
    from label_volumes.addon.png import read_png as read
    from label_volumes.addon.png import to_levels

    return to_levels(read(path))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write RGB in 8-bit levels (rows, cols, 3), row 0 at the top, as an 8-bit PNG."""
    from label_volumes.addon.png import write_png as write

    write(path, np.clip(np.rint(rgb), 0, 255).astype(np.uint8))


def downsample(rgb: np.ndarray, size: int) -> np.ndarray:
    """Box-average a square image down to size x size (its side must be a multiple)."""
    n = rgb.shape[0] // size
    return rgb[: n * size, : n * size].reshape(size, n, size, n, 3).mean(axis=(1, 3))


def rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    d = (a - b) ** 2
    if mask is not None:
        d = d[mask]
    return float(np.sqrt(d.mean()))


def silhouette(rgb: np.ndarray) -> np.ndarray:
    return rgb.min(axis=-1) < WHITE_THRESHOLD


# ----------------------------------------------------------------------------- the worker


def worker(spec: dict) -> None:
    """Runs in a fresh process: build the seed scene once, then render or time builds."""
    import bpy

    from label_volumes.addon.jobs import RenderJob, RenderSettings
    from label_volumes.addon.render_settings import render_still
    from label_volumes.addon.scene_build import build_scene, job_camera, place_camera

    size = int(spec.get("size", 200))
    job = RenderJob(
        source=Path(spec["atlas"]), output=Path("/nonexistent.png"), size=(size, size),
        preset="final", clip_planes=[(0.25, 0.25, 255.25, 0.0, 0.0, -1.0)],
        camera_position=(-256.0, -256.0, 512.0), camera_focal_point=(0.0, 0.0, 255.0),
        camera_view_up=(0.46, -0.80, -0.38), camera_view_angle=30.0,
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
            from label_volumes.addon.render_settings import configure_render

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
    print("RESULT " + json.dumps(obj), flush=True)


def run_worker(spec: dict, timeout: float | None = None) -> tuple[list[dict], bool]:
    """Run the worker in a new process; returns its results and whether it finished in time."""
    proc = subprocess.Popen(
        [PY, __file__, "--worker", json.dumps(spec)], stdout=subprocess.PIPE,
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


# ----------------------------------------------------------------------------- measurements


def whole_command(out: Path, cache: Path) -> float:
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(cache))
    cmd = [CLI, "render", str(LABELS), "--colors", str(COLORS), "-o", str(out),
           "--size", "800", "800", "--preset", "final", *SEED_VIEW]  # fmt: skip
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def log_interp(x_target: float, xs: list[float], ys: list[float]) -> float:
    """y at x_target from the log-log line through the two points bracketing it (or the last
    two, extrapolating)."""
    pts = sorted(zip(xs, ys, strict=True))
    lx = [math.log(x) for x, _ in pts]
    ly = [math.log(y) for _, y in pts]
    t = math.log(x_target)
    i = next((k for k in range(len(lx) - 1) if min(lx[k], lx[k + 1]) <= t <= max(lx[k], lx[k + 1])),
             len(lx) - 2)  # fmt: skip
    if lx[i + 1] == lx[i]:
        return math.exp(ly[i])
    f = (t - lx[i]) / (lx[i + 1] - lx[i])
    return math.exp(ly[i] + f * (ly[i + 1] - ly[i]))


def comparison(atlas: Path, work: Path, size: int, subset: list[int] | None, budget: float,
               tag: str, log) -> dict:  # fmt: skip
    """Reference, ours (final, draft; 3 timed renders each) and the default, on one scene."""
    d = work / tag
    d.mkdir(parents=True, exist_ok=True)
    base = {"atlas": str(atlas), "size": size, "subset": subset}
    ref_renders = [
        {"name": f"ref_{s}", "path": str(d / f"ref_{s}.png"), "depth": 16,
         "settings": {**REF_SETTINGS, "seed": s}}
        for s in (0, 1)
    ]  # fmt: skip
    t = time.perf_counter()
    res, _ = run_worker({**base, "renders": ref_renders})
    log(f"  [{tag}] reference: 2 x {REF_SETTINGS['samples']} spp, step rate 0.25, "
        f"{time.perf_counter() - t:.0f} s")  # fmt: skip
    ra, rb = read_png(d / "ref_0.png"), read_png(d / "ref_1.png")
    ref = (ra + rb) / 2
    mask = silhouette(ref)
    out = {
        "size": size, "ref_noise": rmse(ra, rb) / 2, "ref_noise_mask": rmse(ra, rb, mask) / 2,
        "ref_time": sum(r["time"] for r in res), "mask_fraction": float(mask.mean()),
    }  # fmt: skip

    ours = [{"name": "warmup", "path": str(d / "warmup.png"), "preset": "draft"}]
    for _ in range(3):
        for preset in ("final", "draft"):
            ours.append({"name": preset, "path": str(d / f"{preset}.png"), "preset": preset})
    res, _ = run_worker({**base, "renders": ours})
    for preset in ("final", "draft"):
        times = [r["time"] for r in res if r["name"] == preset]
        img = read_png(d / f"{preset}.png")
        settings = next(r["settings"] for r in res if r["name"] == preset)
        out[preset] = {"time": statistics.median(times), "times": times, "settings": settings,
                       "rmse": rmse(img, ref), "rmse_mask": rmse(img, ref, mask)}  # fmt: skip
        log(f"  [{tag}] {preset}: {out[preset]['time']:.2f} s (median of 3), "
            f"RMSE {out[preset]['rmse']:.2f}")  # fmt: skip

    target = out["final"]["rmse"]
    series = []
    spent = 0.0
    spp = 1
    bound = None
    while True:
        left = budget - spent
        if left <= 5:
            break
        path = d / f"default_{spp}.png"
        t = time.perf_counter()
        res, finished = run_worker(
            {**base, "renders": [{"name": "default", "path": str(path), "preset": "final",
                                  "blender_default_volume": True,
                                  "settings": {"samples": spp}}]},
            timeout=left,
        )  # fmt: skip
        wall = time.perf_counter() - t
        spent += wall
        if not finished:
            ran = next((r["unfinished_render_seconds"] for r in res
                        if "unfinished_render_seconds" in r), 0.0)  # fmt: skip
            bound = {"spp": spp, "seconds": ran}
            log(f"  [{tag}] default, {spp} spp: no image after {ran:.0f} s of rendering "
                "(stopped)")  # fmt: skip
            break
        img = read_png(path)
        e = rmse(img, ref)
        series.append({"spp": spp, "time": res[0]["time"], "rmse": e,
                       "rmse_mask": rmse(img, ref, mask)})  # fmt: skip
        log(f"  [{tag}] default, {spp} spp: {res[0]['time']:.1f} s, RMSE {e:.2f}")
        if e <= target:
            break
        spp *= 4
    out["default_series"] = series
    out["default_settings"] = res[0]["settings"] if series and finished else None
    out["default_budget"] = budget
    out["default_stopped"] = bound
    t_ours = out["final"]["time"]
    reached = [p for p in series if p["rmse"] <= target]
    missed = [p for p in series if p["rmse"] > target]
    # measured lower bound: the render with the most samples that had not reached our RMSE
    # (more samples only add time), or the stopped render
    low = missed[-1]["time"] if missed else 0.0
    if bound:
        low = max(low, bound["seconds"])
    out["default_lower_bound"] = low
    if len(series) >= 2:
        # samples needed for our RMSE: log-log interpolation of RMSE(spp) (extrapolated from
        # the last two points if never reached); its time: linear in spp between the two
        # renders around it (local, so a load spike elsewhere in the series does not matter)
        spp_eq = log_interp(target, [p["rmse"] for p in series], [p["spp"] for p in series])
        lo, hi = (missed[-1], reached[0]) if reached and missed else (series[-2], series[-1])
        per_sample = max(0.0, (hi["time"] - lo["time"]) / (hi["spp"] - lo["spp"]))
        t_eq = max(low, lo["time"] + per_sample * (spp_eq - lo["spp"]))
        out["default_spp_at_equal_rmse"] = spp_eq
        out["default_time_fit"] = {"seconds": lo["time"] - per_sample * lo["spp"],
                                   "per_sample": per_sample}  # fmt: skip
        out["default_time_at_equal_rmse"] = t_eq
        out["kind"] = "interpolated" if reached and missed else "extrapolated"
    elif reached:
        out["default_time_at_equal_rmse"] = reached[0]["time"]
        out["kind"] = "at 1 spp (upper bound)"
    else:
        out["default_time_at_equal_rmse"] = low
        out["kind"] = "lower bound"
    out["ratio"] = out["default_time_at_equal_rmse"] / t_ours
    out["ratio_lower_bound"] = low / t_ours
    if subset and series:
        out["default_prep_per_structure"] = series[0]["time"] / len(subset)
    return out


# ----------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--size", type=int, default=200, help="comparison size (default 200)")
    ap.add_argument(
        "--default-budget",
        type=float,
        default=150.0,
        help="seconds for the default settings on the full scene (default 150)",
    )
    ap.add_argument(
        "--subset-budget",
        type=float,
        default=240.0,
        help="seconds for the default settings on the 4-structure part (240)",
    )
    ap.add_argument("--quick", action="store_true", help="one run each in (a), skip the part")
    args = ap.parse_args(argv)
    if args.worker:
        worker(json.loads(args.worker))
        return 0
    if not LABELS.is_file() or not REFERENCE_PNG.is_file():
        print(f"skipped: the seed is not in {SEED} (needs ../shared next to the repository)")
        return 0
    RESULTS.mkdir(parents=True, exist_ok=True)

    def log(text: str) -> None:
        print(text, flush=True)

    start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="lv-bench-"))
    try:
        # (a) the whole command, cold then warm cache
        log("(a) whole command, 800 x 800 --preset final")
        runs = 1 if args.quick else 2
        cold, warm = [], []
        cache = work / "cache-warm"
        for n in range(runs):
            c = work / f"cache-cold-{n}"
            cold.append(whole_command(work / f"cold_{n}.png", c))
            log(f"  empty cache: {cold[-1]:.1f} s")
            if n == 0:
                shutil.move(str(c), str(cache))
            else:
                shutil.rmtree(c)
        for n in range(runs):
            warm.append(whole_command(work / f"warm_{n}.png", cache))
            log(f"  warm cache:  {warm[-1]:.1f} s")
        folder = next(p for p in cache.iterdir() if (p / "atlas.json").is_file())

        # side-by-side figure and 800 px agreement with the seed's reference
        ours800 = read_png(work / "warm_0.png")
        shutil.copy(work / "warm_0.png", RESULTS / "seed_final_800.png")
        vtk_ref = read_png(REFERENCE_PNG)
        gap = np.full((ours800.shape[0], 16, 3), 255.0)
        write_png(RESULTS / "seed_side_by_side.png", np.concatenate([ours800, gap, vtk_ref], 1))
        m_ours, m_ref = silhouette(ours800), silhouette(vtk_ref)
        both = m_ours & m_ref
        iou = float(both.sum() / (m_ours | m_ref).sum())
        colour = float(np.abs(ours800[both] - vtk_ref[both]).mean())

        # (b) scene build
        log("(b) scene build, 149 structures (5 builds in one process)")
        res, _ = run_worker({"atlas": str(folder), "build_repeats": 5})
        builds = res[0]["build_times"]
        log(f"  median {statistics.median(builds):.2f} s of {[round(b, 2) for b in builds]}")

        # (c) speed/error comparisons
        log(f"(c) speed/error at {args.size} x {args.size} px")
        full = comparison(folder, work, args.size, None, args.default_budget, "full", log)
        part = None
        if not args.quick:
            part = comparison(folder, work, args.size, SUBSET, args.subset_budget, "part", log)
        figure(work, RESULTS / "speed_error.png", full, part)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    total = time.perf_counter() - start
    md = summary(cold, warm, builds, iou, colour, full, part, args, total)
    (RESULTS / "render.md").write_text(md, encoding="utf-8")
    print()
    print(md)
    return 0


def figure(work: Path, path: Path, full: dict, part: dict | None) -> None:
    """Reference | final | draft | best default, per compared scene, one row each."""
    rows = []
    for tag, res in (("full", full), ("part", part)):
        if res is None:
            continue
        d = work / tag
        ref = (read_png(d / "ref_0.png") + read_png(d / "ref_1.png")) / 2
        tiles = [ref, read_png(d / "final.png"), read_png(d / "draft.png")]
        if res["default_series"]:
            tiles.append(read_png(d / f"default_{res['default_series'][-1]['spp']}.png"))
        else:
            tiles.append(np.full_like(ref, 200.0))
        gap = np.full((ref.shape[0], 8, 3), 255.0)
        row = []
        for t in tiles:
            row += [t, gap]
        rows.append(np.concatenate(row[:-1], 1))
        rows.append(np.full((8, rows[-1].shape[1], 3), 255.0))
    write_png(path, np.concatenate(rows[:-1], 0))


def summary(cold, warm, builds, iou, colour, full, part, args, total) -> str:
    med = statistics.median
    s = []
    s.append("# Render benchmark: the seed scene\n")
    s.append(f"Written by `benchmarks/render.py` ({time.strftime('%Y-%m-%d %H:%M')}, "
             f"{os.cpu_count()} CPU cores shared with other jobs: times are noisy, medians of "
             f"the runs listed; whole benchmark {total / 60:.1f} min).\n")  # fmt: skip
    s.append("| measurement | result | requirement |")
    s.append("| --- | --- | --- |")
    s.append(f"| (a) whole `label-volumes render`, 800 x 800 `--preset final`, empty cache "
             f"(conversion included) | {med(cold):.1f} s ({', '.join(f'{t:.1f}' for t in cold)}) "
             f"| <= 20 s |")  # fmt: skip
    s.append(f"| (a) the same, warm cache | {med(warm):.1f} s "
             f"({', '.join(f'{t:.1f}' for t in warm)}) | |")  # fmt: skip
    s.append(f"| (b) scene build, 149 structures (atlas + looks + clip + camera) | "
             f"{med(builds):.2f} s (median of {len(builds)}) | < 1 s |")  # fmt: skip
    for tag, res in (("full scene, 149 structures", full), ("4-structure part", part)):
        if res is None:
            continue
        n = res["size"]
        f, dr = res["final"], res["draft"]
        s.append(f"| (c) {tag}, {n} px: `final` | {f['time']:.2f} s, RMSE {f['rmse']:.2f} "
                 f"(in silhouette {f['rmse_mask']:.2f}) | |")  # fmt: skip
        s.append(f"| (c) {tag}, {n} px: `draft` | {dr['time']:.2f} s, RMSE {dr['rmse']:.2f} "
                 f"(in silhouette {dr['rmse_mask']:.2f}) | |")  # fmt: skip
        for p in res["default_series"]:
            s.append(f"| (c) {tag}, {n} px: Blender default volume settings, {p['spp']} spp "
                     f"| {p['time']:.1f} s, RMSE {p['rmse']:.2f} "
                     f"(in silhouette {p['rmse_mask']:.2f}) | |")  # fmt: skip
        if res["default_stopped"]:
            b = res["default_stopped"]
            s.append(f"| (c) {tag}, {n} px: Blender default volume settings, {b['spp']} spp "
                     f"| no image after {b['seconds']:.0f} s (stopped) | |")  # fmt: skip
        t_eq = res["default_time_at_equal_rmse"]
        pre = {"lower bound": ">= ", "extrapolated": "~ "}.get(res["kind"], "")
        if res.get("default_spp_at_equal_rmse"):
            fit = res["default_time_fit"]
            s.append(f"| (c) {tag}: default's samples for `final`'s RMSE (log-log in spp) | "
                     f"{res['default_spp_at_equal_rmse']:.0f} spp; locally {fit['seconds']:.1f} s"
                     f" + {fit['per_sample']:.3f} s/spp | |")  # fmt: skip
            only = fit["per_sample"] * res["default_spp_at_equal_rmse"]
            s.append(f"| (c) {tag}: the same, sampling alone (preparation excluded) | "
                     f"{only:.1f} s = {only / res['final']['time']:.0f}x `final`'s whole "
                     "render | |")  # fmt: skip
        s.append(f"| (c) {tag}: default's time to reach `final`'s RMSE ({res['kind']}) | "
                 f"{pre}{t_eq:.1f} s (measured lower bound {res['default_lower_bound']:.1f} s)"
                 " | |")  # fmt: skip
        s.append(f"| (c) {tag}: **speed-up of `final` at equal or lower error** | "
                 f"**{pre}{res['ratio']:.0f}x** (lower bound {res['ratio_lower_bound']:.0f}x)"
                 " | >= 5x |")  # fmt: skip
        if res.get("default_prep_per_structure"):
            k = res["default_prep_per_structure"]
            s.append(f"| (c) {tag}: default's 1-spp time per structure | {k:.1f} s "
                     f"(x 149 structures ~ {149 * k / 60:.0f} min for the full scene, an "
                     "estimate) | |")  # fmt: skip
        s.append(f"| (c) {tag}: reference's own noise (RMSE half A vs B / 2) | "
                 f"{res['ref_noise']:.2f} (in silhouette {res['ref_noise_mask']:.2f}); "
                 f"{res['ref_time']:.0f} s | |")  # fmt: skip
    s.append(f"| seed reference `4-gpu-raycast-clipped.png` vs ours, 800 px: silhouette IoU "
             f"| {iou:.3f} | same silhouette |")  # fmt: skip
    s.append(f"| the same: mean colour difference inside both silhouettes | "
             f"{colour:.1f} / 255 per channel | same colours |")  # fmt: skip
    s.append("")
    s.append("RMSE is in 8-bit sRGB levels (0..255) over the whole image (brain pixels in "
             "parentheses), against the reference: biased ray marching at step rate 0.25 and "
             f"max steps 4096, 2 x {REF_SETTINGS['samples']} samples with different seeds "
             "averaged, 16-bit PNG. Blender's default volume settings: `volume_biased` False "
             "(unbiased null scattering), step rate and max steps at Blender's defaults, all "
             "else as in `final`. Its cost on this scene is dominated by per-object "
             "preparation before the first sample (see the per-structure row), so on the full "
             "scene the time to our error is a lower bound (how long its render ran before "
             "it was stopped); on the 4-structure part the default's samples are raised "
             "x4 until it matches our RMSE or its budget is spent, and the time at equal "
             "RMSE is found from the sample count at equal RMSE (log-log interpolation, "
             "extrapolated from the last two points if it never got there: marked ~) and the "
             "time, linear in spp, between the two renders around that count. Figures: "
             "`seed_side_by_side.png` (ours, 800 px `final` | the seed's VTK GPU ray cast), "
             "`speed_error.png` (per row: "
             "reference | final | draft | default at its highest sample count; full scene, "
             "then the part).")  # fmt: skip
    s.append("")
    s.append("```json")
    s.append(json.dumps({"cold": cold, "warm": warm, "builds": builds, "full": full,
                         "part": part}, indent=1, default=str))  # fmt: skip
    s.append("```")
    return "\n".join(s) + "\n"


if __name__ == "__main__":
    sys.exit(main())

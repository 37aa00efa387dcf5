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

The scene-building and rendering process is in render_worker.py, the images, error measures,
figure and summary table in render_report.py.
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
from collections.abc import Callable
from pathlib import Path

import numpy as np
from common import RESULTS, SEED_ATLAS, SEED_COLORS, SEED_SOURCE
from render_report import figure, read_png, rmse, silhouette, summary, write_png
from render_worker import PY, REF_SETTINGS, run_worker, worker

SEED = SEED_ATLAS.parent
REFERENCE_PNG = SEED / "reference" / "4-gpu-raycast-clipped.png"
CLI = str(Path(PY).with_name("label-volumes"))

SEED_VIEW = [
    "--camera-position", "-256", "-256", "512",
    "--camera-focal-point", "0", "0", "255",
    "--camera-view-up", "0.46", "-0.80", "-0.38",
    "--camera-view-angle", "30",
    "--clip-plane", "0.25", "0.25", "255.25", "0", "0", "-1",
    "--unit-distance", "1",  # the seed's (VTK's default), not the atlas's own 0.5 mm voxel
]  # fmt: skip
SUBSET = [19, 23, 144, 133]


# ----------------------------------------------------------------------------- measurements


def whole_command(out: Path, cache: Path) -> float:
    """Wall time of one whole ``label-volumes render`` of the seed scene with this cache."""
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(cache))
    cmd = [CLI, "render", str(SEED_SOURCE), "--colors", str(SEED_COLORS), "-o", str(out),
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


def render_reference(
    base: dict, d: Path, tag: str, log: Callable[[str], None]
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The many-sample reference (two seeds averaged), its silhouette, and its measures: its own
    noise (RMSE between the two halves / 2), overall and in the silhouette, its time and the
    silhouette's share of the image."""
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
    measures = {
        "ref_noise": rmse(ra, rb) / 2, "ref_noise_mask": rmse(ra, rb, mask) / 2,
        "ref_time": sum(r["time"] for r in res), "mask_fraction": float(mask.mean()),
    }  # fmt: skip
    return ref, mask, measures


def render_ours(
    base: dict, d: Path, ref: np.ndarray, mask: np.ndarray, tag: str, log: Callable[[str], None]
) -> dict:
    """Our ``final`` and ``draft`` presets, 3 timed renders each after a warm-up: per preset its
    median time, the times, its settings and its RMSE against ``ref`` (overall, in ``mask``)."""
    ours = [{"name": "warmup", "path": str(d / "warmup.png"), "preset": "draft"}]
    for _ in range(3):
        for preset in ("final", "draft"):
            ours.append({"name": preset, "path": str(d / f"{preset}.png"), "preset": preset})
    res, _ = run_worker({**base, "renders": ours})
    out = {}
    for preset in ("final", "draft"):
        times = [r["time"] for r in res if r["name"] == preset]
        img = read_png(d / f"{preset}.png")
        settings = next(r["settings"] for r in res if r["name"] == preset)
        out[preset] = {"time": statistics.median(times), "times": times, "settings": settings,
                       "rmse": rmse(img, ref), "rmse_mask": rmse(img, ref, mask)}  # fmt: skip
        log(f"  [{tag}] {preset}: {out[preset]['time']:.2f} s (median of 3), "
            f"RMSE {out[preset]['rmse']:.2f}")  # fmt: skip
    return out


def render_default_series(
    base: dict, d: Path, ref: np.ndarray, mask: np.ndarray, target: float, budget: float,
    tag: str, log: Callable[[str], None],
) -> tuple[list[dict], dict | None, dict | None]:  # fmt: skip
    """Blender's default volume settings at 1, 4, 16... spp until an RMSE at or below ``target``
    or the ``budget`` (seconds) is spent: the series (spp, time, RMSE per render), the settings
    of the last render if it finished, and the stopped render (spp, seconds) if one was."""
    series = []
    spent = 0.0
    spp = 1
    bound = None
    res: list[dict] = []
    finished = False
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
    settings = res[0]["settings"] if series and finished else None
    return series, settings, bound


def time_at_equal_error(
    series: list[dict], bound: dict | None, target: float, t_ours: float
) -> dict:
    """The default's time to reach our RMSE ``target``: a measured lower bound, the estimate
    (interpolated, extrapolated, at 1 spp or the lower bound, as ``kind`` says) and both over
    our time ``t_ours``."""
    out: dict = {}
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
    return out


def comparison(atlas: Path, work: Path, size: int, subset: list[int] | None, budget: float,
               tag: str, log: Callable[[str], None]) -> dict:  # fmt: skip
    """Reference, ours (final, draft; 3 timed renders each) and the default, on one scene."""
    d = work / tag
    d.mkdir(parents=True, exist_ok=True)
    base = {"atlas": str(atlas), "size": size, "subset": subset}
    ref, mask, ref_measures = render_reference(base, d, tag, log)
    out = {"size": size, **ref_measures}
    out.update(render_ours(base, d, ref, mask, tag, log))

    target = out["final"]["rmse"]
    series, settings, bound = render_default_series(base, d, ref, mask, target, budget, tag, log)
    out["default_series"] = series
    out["default_settings"] = settings
    out["default_budget"] = budget
    out["default_stopped"] = bound
    out.update(time_at_equal_error(series, bound, target, out["final"]["time"]))
    if subset and series:
        out["default_prep_per_structure"] = series[0]["time"] / len(subset)
    return out


# ----------------------------------------------------------------------------- main


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line: sizes, budgets, --quick, and the hidden --worker SPEC."""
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
    return ap.parse_args(argv)


def log(text: str) -> None:
    """A progress line, printed at once."""
    print(text, flush=True)


def time_whole_commands(work: Path, runs: int) -> tuple[list[float], list[float], Path]:
    """(a) The whole command ``runs`` times with an empty cache, then with the first run's cache
    warm: the cold times, the warm times and the warm cache."""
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
    return cold, warm, cache


def seed_agreement(ours_png: Path) -> tuple[float, float]:
    """Our 800 px render beside the seed's reference (written into results/) and their
    agreement: silhouette IoU and mean colour difference inside both silhouettes."""
    ours800 = read_png(ours_png)
    shutil.copy(ours_png, RESULTS / "seed_final_800.png")
    vtk_ref = read_png(REFERENCE_PNG)
    gap = np.full((ours800.shape[0], 16, 3), 255.0)
    write_png(RESULTS / "seed_side_by_side.png", np.concatenate([ours800, gap, vtk_ref], 1))
    m_ours, m_ref = silhouette(ours800), silhouette(vtk_ref)
    both = m_ours & m_ref
    iou = float(both.sum() / (m_ours | m_ref).sum())
    colour = float(np.abs(ours800[both] - vtk_ref[both]).mean())
    return iou, colour


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (or, with ``--worker SPEC``, one measurement process)."""
    args = parse_args(argv)
    if args.worker:
        worker(json.loads(args.worker))
        return 0
    if not SEED_SOURCE.is_file() or not REFERENCE_PNG.is_file():
        print(f"skipped: the seed is not in {SEED} (needs ../shared next to the repository)")
        return 0
    RESULTS.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="lv-bench-"))
    try:
        # (a) the whole command, cold then warm cache
        log("(a) whole command, 800 x 800 --preset final")
        cold, warm, cache = time_whole_commands(work, 1 if args.quick else 2)
        folder = next(p for p in cache.iterdir() if (p / "atlas.json").is_file())

        # side-by-side figure and 800 px agreement with the seed's reference
        iou, colour = seed_agreement(work / "warm_0.png")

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


if __name__ == "__main__":
    sys.exit(main())

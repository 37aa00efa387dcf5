"""Images and the report of the render benchmark (benchmarks/render.py).

PNG I/O through the add-on's VTK codec, the error measures (RMSE in 8-bit sRGB levels, the
silhouette on the white background), the comparison figure and the Markdown summary table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
from render_worker import REF_SETTINGS

WHITE_THRESHOLD = 250  # a pixel is "brain" when some channel is below this (white background)


# ----------------------------------------------------------------------------- PNG I/O (VTK)


def read_png(path: Path) -> np.ndarray:
    """RGB as float64 in 8-bit levels (16-bit PNGs scaled), row 0 at the top."""
    from label_volumes.addon.image.png import read_png as read
    from label_volumes.addon.image.png import to_levels

    return to_levels(read(path))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write RGB in 8-bit levels (rows, cols, 3), row 0 at the top, as an 8-bit PNG."""
    from label_volumes.addon.image.png import write_png as write

    write(path, np.clip(np.rint(rgb), 0, 255).astype(np.uint8))


def rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Root-mean-square difference of two images (only the pixels in ``mask`` if given)."""
    d = (a - b) ** 2
    if mask is not None:
        d = d[mask]
    return float(np.sqrt(d.mean()))


def silhouette(rgb: np.ndarray) -> np.ndarray:
    """The brain pixels: where some channel is below WHITE_THRESHOLD (white background)."""
    return rgb.min(axis=-1) < WHITE_THRESHOLD


# ----------------------------------------------------------------------------- the report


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


def summary_head(
    cold: list[float], warm: list[float], builds: list[float], total: float
) -> list[str]:
    """The title, the note on how it was run, the table's header and rows (a) and (b)."""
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
    return s


def comparison_rows(tag: str, res: dict) -> list[str]:
    """The table's rows (c) for one compared scene (``res``, from render.comparison)."""
    s = []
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
    return s


def summary_notes() -> str:
    """The paragraph under the table: what RMSE, the reference and the default are, and how the
    default's time at equal error is found."""
    return ("RMSE is in 8-bit sRGB levels (0..255) over the whole image (brain pixels in "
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


def summary(
    cold: list[float],
    warm: list[float],
    builds: list[float],
    iou: float,
    colour: float,
    full: dict,
    part: dict | None,
    args: argparse.Namespace,
    total: float,
) -> str:
    """The Markdown of benchmarks/results/render.md: the table, its notes and the raw data."""
    s = summary_head(cold, warm, builds, total)
    for tag, res in (("full scene, 149 structures", full), ("4-structure part", part)):
        if res is None:
            continue
        s += comparison_rows(tag, res)
    s.append(f"| seed reference `4-gpu-raycast-clipped.png` vs ours, 800 px: silhouette IoU "
             f"| {iou:.3f} | same silhouette |")  # fmt: skip
    s.append(f"| the same: mean colour difference inside both silhouettes | "
             f"{colour:.1f} / 255 per channel | same colours |")  # fmt: skip
    s.append("")
    s.append(summary_notes())
    s.append("")
    s.append("```json")
    s.append(json.dumps({"cold": cold, "warm": warm, "builds": builds, "full": full,
                         "part": part}, indent=1, default=str))  # fmt: skip
    s.append("```")
    return "\n".join(s) + "\n"

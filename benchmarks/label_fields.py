"""Label fields of the general kind, measured side by side in one run.

    .venv/bin/python benchmarks/label_fields.py [--repeat 3]

1. An intensity image given by mistake (an MNI-sized int16 T1-like image, 182 x 218 x 182,
   thousands of distinct values): how long ``label-volumes convert`` takes to refuse it, against
   a process that only reads the same file.
2. A cell segmentation: 10,000 compact labels at 256^3 (uint16 NIfTI): the whole
   ``label-volumes convert`` command, wall time and peak memory, against the same read-only
   floor.

Each command runs in its own process, as a user runs it. Prints medians and ratios and writes
benchmarks/results/label_fields.md.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import repeat_args, write_report

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the generated fields the tests use too

import fields  # noqa: E402

BIN = Path(sys.executable).parent

READ_ONLY = (
    "import sys; from label_volumes.convert.readers import read_label_field; "
    "a = read_label_field(sys.argv[1]).labels; print(int(a.max()))"
)
PEAK = (
    "import resource, sys; from label_volumes.cli import main; code = main(sys.argv[1:]); "
    "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, code)"
)


def timed(cmd: list[str]) -> tuple[float, str, int]:
    """Wall seconds, standard output and exit code of one child process."""
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    return time.perf_counter() - start, done.stdout + done.stderr, done.returncode


def write_nifti(path: Path, a: np.ndarray) -> Path:
    """Save with nibabel (a test dependency), 1 mm voxels."""
    import nibabel as nib

    nib.save(nib.Nifti1Image(a, np.eye(4)), str(path))
    return path


def measure_intensity_image(tmp: Path, cli: list[str], repeat: int) -> tuple[dict, str]:
    """1. The intensity image: its rows of the results, and the message ``convert`` refuses it
    with (each refusal checked)."""
    med = statistics.median
    t1 = fields.intensity_image(n=218, seed=1, amplitude=5000.0)  # ~6,000 grey levels
    t1 = np.ascontiguousarray(t1[18:200, :, 18:200])
    t1_path = write_nifti(tmp / "t1.nii.gz", t1.astype(np.int16))
    distinct = int(np.unique(t1[t1 != 0]).size)
    read_t, refuse_t = [], []
    message = ""
    for _ in range(repeat):
        read_t.append(timed([sys.executable, "-c", READ_ONLY, str(t1_path)])[0])
        wall, message, code = timed([*cli, str(t1_path), "-o", str(tmp / "t1_out")])
        assert code == 1 and "intensity image" in message, message
        refuse_t.append(wall)
    rows = {
        "intensity_dims": list(t1.shape),
        "intensity_distinct_values": distinct,
        "intensity_read_only_s": med(read_t),
        "intensity_refusal_s": med(refuse_t),
    }
    return rows, message


def measure_cells(tmp: Path, cli: list[str], repeat: int) -> dict:
    """2. 10,000 cells at 256^3: their rows of the results (each conversion checked)."""
    med = statistics.median
    cells = fields.cells(n=256, count=10_000)
    cells_path = write_nifti(tmp / "cells.nii.gz", cells)
    floor_t, conv_t = [], []
    for _ in range(repeat):
        floor_t.append(timed([sys.executable, "-c", READ_ONLY, str(cells_path)])[0])
        wall, out, code = timed([*cli, str(cells_path), "-o", str(tmp / "cells"), "--force"])
        assert code == 0, out
        conv_t.append(wall)
    _, out, code = timed(
        [sys.executable, "-c", PEAK, "convert", str(cells_path), "-o", str(tmp / "mem")]
    )
    peak_mb = int(out.split()[-2]) / 1024
    manifest = json.loads((tmp / "cells" / "atlas.json").read_text())
    size_mb = sum(p.stat().st_size for p in (tmp / "cells").rglob("*") if p.is_file()) / 1e6
    return {
        "cells_dims": list(cells.shape),
        "cells_structures": len(manifest["structures"]),
        "cells_read_only_s": med(floor_t),
        "cells_convert_s": med(conv_t),
        "cells_convert_over_read": med(conv_t) / med(floor_t),
        "cells_peak_rss_mb": peak_mb,
        "cells_output_mb": size_mb,
    }


def print_summary(rows: dict, message: str) -> None:
    """The results as lines for the terminal, then as one JSON line."""
    print(
        f"intensity image {tuple(rows['intensity_dims'])} int16, "
        f"{rows['intensity_distinct_values']} distinct values:"
    )
    print(f"  read only (own process)        {rows['intensity_read_only_s']:6.2f} s")
    print(f"  label-volumes convert refuses  {rows['intensity_refusal_s']:6.2f} s")
    print(f"  its message: {message.strip()}")
    print(f"cell segmentation {tuple(rows['cells_dims'])}, {rows['cells_structures']} labels:")
    print(f"  read only (own process)        {rows['cells_read_only_s']:6.2f} s")
    print(
        f"  label-volumes convert          {rows['cells_convert_s']:6.2f} s = "
        f"{rows['cells_convert_over_read']:.1f}x the read; "
        f"peak {rows['cells_peak_rss_mb']:.0f} MB; {rows['cells_output_mb']:.0f} MB written"
    )
    print(json.dumps(rows))


def report_lines(rows: dict) -> list[str]:
    """benchmarks/results/label_fields.md above its JSON block: a title and the table."""
    return [
        "# Label fields of the general kind",
        "",
        f"Written by `benchmarks/label_fields.py --repeat {rows['repeats']}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}, 2 CPU cores; medians, each command its own "
        "process).",
        "",
        "| measurement | result |",
        "| --- | --- |",
        f"| intensity image {tuple(rows['intensity_dims'])} int16, "
        f"{rows['intensity_distinct_values']} values: read only "
        f"| {rows['intensity_read_only_s']:.2f} s |",
        f"| the same: `convert` refuses it | {rows['intensity_refusal_s']:.2f} s |",
        f"| 10,000 cells at 256^3: read only | {rows['cells_read_only_s']:.2f} s |",
        f"| the same: `convert` (whole command) | {rows['cells_convert_s']:.2f} s = "
        f"{rows['cells_convert_over_read']:.1f}x the read |",
        f"| the same: peak memory (max RSS) | {rows['cells_peak_rss_mb']:.0f} MB |",
        f"| the same: output | {rows['cells_output_mb']:.0f} MB in {rows['cells_structures']} "
        "VDB files |",
    ]


def main() -> int:
    """Measure both fields, print the results and write benchmarks/results/label_fields.md."""
    args = repeat_args(__doc__)
    tmp = Path(tempfile.mkdtemp(prefix="lv-fields-"))
    cli = [str(BIN / "label-volumes"), "convert"]
    intensity, message = measure_intensity_image(tmp, cli, args.repeat)
    cells = measure_cells(tmp, cli, args.repeat)
    rows = {**intensity, **cells, "repeats": args.repeat}
    print_summary(rows, message)
    write_report("label_fields.md", report_lines(rows), rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

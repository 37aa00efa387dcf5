"""Test helpers in one place: sample paths, the CLI runner, PNG pixels and VDB grids read back.

Everything here reads results independently of the code under test where it can: PNGs through
VTK's codec, VDB files through OpenVDB alone, as another tool would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from label_volumes.addon.png import read_png, to_levels
from label_volumes.cli import main
from label_volumes.convert.colors import linear_to_srgb
from label_volumes.convert.vdb import openvdb

__all__ = [
    "COLORS",
    "DATA",
    "ROOT",
    "SAMPLE",
    "SAMPLE_COLORS",
    "SAMPLE_LABELS",
    "SEED_ATLAS",
    "SEED_REFERENCE",
    "SHARED",
    "dense",
    "read_grids",
    "read_png",
    "read_rgb_levels",
    "run",
    "srgb8",
]

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
SHARED = ROOT.parent / "shared"
SEED_ATLAS = SHARED / "seed" / "nac_brain_atlas"
SEED_REFERENCE = SHARED / "seed" / "reference"
#: The synthetic sample label field committed in data/ and its colour table.
SAMPLE_LABELS = DATA / "sample_labels.mha"
SAMPLE_COLORS = DATA / "sample_colors.txt"
#: The same as strings, for command lines.
SAMPLE = str(SAMPLE_LABELS)
COLORS = str(SAMPLE_COLORS)


def run(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``label-volumes ARGS`` in this process: (exit code, stdout, stderr).

    argparse's own exits (``SystemExit``) are returned as their exit code.
    """
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def srgb8(linear: float) -> float:
    """The 8-bit sRGB code of a linear value."""
    return 255.0 * float(linear_to_srgb(linear))


def read_rgb_levels(path: Path) -> np.ndarray:
    """A PNG's RGB as float64 in 8-bit levels, row 0 at the top."""
    return to_levels(read_png(path))


def read_grids(path: Path) -> list:
    """Every grid of a VDB file."""
    grids, _ = openvdb().readAll(str(path))
    return grids


def dense(grid) -> tuple[np.ndarray, tuple[int, int, int]]:
    """The grid's active bounding box as a dense float32 array and its first index."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    shape = tuple(h - low + 1 for low, h in zip(lo, hi, strict=True))
    a = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(a, ijk=lo)
    return a, tuple(lo)

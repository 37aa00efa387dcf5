"""What every benchmark script shares: its --repeat argument and its results file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: The seed atlas in ../shared (benchmarks skip where it is absent).
SEED_ATLAS = ROOT.parent / "shared" / "seed" / "nac_brain_atlas"
SEED_SOURCE = SEED_ATLAS / "brain_segmentation.mha"
SEED_COLORS = SEED_ATLAS / "colorfile.txt"


def repeat_args(doc: str, default: int = 3) -> argparse.Namespace:
    """Parse the benchmark's command line: ``--repeat N`` (runs per measurement)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=default)
    return parser.parse_args()


def missing(path: Path, what: str = "the seed atlas") -> bool:
    """True (after saying so) where the input the benchmark needs is absent."""
    if path.is_file():
        return False
    print(f"benchmark skipped: {what} is not at {path}")
    return True


def write_report(name: str, lines: list[str], data: dict) -> Path:
    """Write ``lines`` and ``data`` as a JSON block into benchmarks/results/``name``."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / name
    body = [*lines, "", "```json", json.dumps(data, indent=1), "```"]
    path.write_text("\n".join(body) + "\n", encoding="utf-8")
    return path

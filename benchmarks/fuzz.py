"""Damaged inputs for every reader: seeded mutations of valid files, each converted in a child.

    .venv/bin/python benchmarks/fuzz.py [--cases 200] [--seed 0]

For each format (MetaImage raw and zlib, NRRD raw and gzip, NIfTI plain and gzip, MGH, MGZ,
VTI, a BrainGlobe folder, an OME-Zarr group, a colour table, a TOML batch file) ``--cases``
mutations of a small valid input (truncated, bits flipped in the header or anywhere, a number
of a text header made absurd: 0, -5, 1e12, nan, inf; a binary header field overwritten; a
compressed payload cut short: tests/fuzzing.py). Each is converted (the TOML file: planned
as a render batch) in a forked child limited to 10 s and 4 GB of address space. A case passes
when it converts or is refused in one line with nothing written; a traceback, a crash, a hang
or output left behind fails it.

Writes benchmarks/results/fuzz.md: per format the cases, how they ended, the longest answer
and the largest peak memory, and every failing case.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

from common import ROOT, write_report

sys.path.insert(0, str(ROOT / "tests"))
from fuzzing import SEEDS, TIME_LIMIT_S, Outcome, fuzz


def report(outcomes: list[Outcome], cases: int, seed: int, load: float) -> list[str]:
    """The results file's lines."""
    lines = [
        "# Readers under damaged input (benchmarks/fuzz.py)",
        "",
        f"Load average at the start: {load:.2f} (2 cores). {cases} seeded mutations per format "
        f"(seed {seed}), each in a child process limited to {TIME_LIMIT_S:g} s and 4 GB.",
        "",
        "| format | cases | converted | refused in one line | failed | longest | peak memory |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in SEEDS:
        mine = [o for o in outcomes if o.seed == s.name]
        if not mine:
            continue
        count = Counter(o.result for o in mine)
        failed = len(mine) - count["converted"] - count["refused"]
        lines.append(
            f"| {s.name} | {len(mine)} | {count['converted']} | {count['refused']} | {failed} "
            f"| {max(o.seconds for o in mine):.2f} s | {max(o.peak_mb for o in mine):.0f} MB |"
        )
    bad = [o for o in outcomes if not o.ok]
    total = len(outcomes)
    lines += ["", f"{total - len(bad)} of {total} cases answered correctly."]
    if bad:
        lines += ["", "Failures:", ""]
        lines += [f"- {o.seed}, {o.mutation}: {o.result} ({o.message[:200]})" for o in bad]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--format", action="append", help="only these formats (by name)")
    args = ap.parse_args()
    seeds = tuple(s for s in SEEDS if not args.format or s.name in args.format)
    load = os.getloadavg()[0]

    def show(o: Outcome) -> None:
        if not o.ok:
            print(f"FAIL {o.seed}: {o.mutation}: {o.result} {o.message[:300]}", flush=True)

    with tempfile.TemporaryDirectory(prefix="lv-fuzz-") as tmp:
        outcomes = fuzz(seeds, args.cases, Path(tmp), args.seed, on_case=show)
    lines = report(outcomes, args.cases, args.seed, load)
    data = {"load_average_1min": load, "cases": [o.__dict__ for o in outcomes if not o.ok]}
    path = write_report("fuzz.md", lines, data)
    print("\n".join(lines))
    print(f"written: {path.relative_to(ROOT)}", file=sys.stderr)
    return 0 if all(o.ok for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())

"""The same render twice gives the same PNG bytes, not only the same pixels.

Blender stamps the date, the time and the file's name (a hidden temporary of a new name each
time) into an image's metadata, and Cycles its render and sync times: the render settings
leave Blender's out (addon/render/settings.py, ``UNSTABLE_STAMPS``) and a PNG is written again
without any (addon/render/still.py), so checksum-based pipelines can compare runs. EXR and
TIFF files keep Cycles' times (not byte-reproducible yet).
"""

from __future__ import annotations

import time

import pytest

from helpers import COLORS, SAMPLE, run

pytestmark = pytest.mark.render


@pytest.mark.parametrize(("name", "preset"), [
    ("a.png", "draft"),
    ("a.png", "final"),  # denoised: rendered larger and cropped
    ("a.png", "--transparent"),
])  # fmt: skip
def test_two_runs_write_the_same_bytes(capsys, tmp_path, name, preset):
    written = []
    for run_dir in ("one", "two"):
        out = tmp_path / run_dir / name
        out.parent.mkdir()
        look = ["--transparent"] if preset.startswith("--") else ["--preset", preset]
        code, _, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o",
                           str(out), "--size", "48", "48", *look)  # fmt: skip
        assert code == 0, err
        written.append(out.read_bytes())
        time.sleep(1.1)  # a date or time stamp would differ
    assert len(written[0]) > 1000
    assert written[0] == written[1]

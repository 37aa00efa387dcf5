"""The same render twice gives the same bytes, not only the same pixels, in every format.

Blender stamps the date, the time and the file's name (a hidden temporary of a new name each
time) into an image's metadata, Cycles its render and sync times, and OpenImageIO the date into
a TIFF: the render settings leave Blender's out (addon/render/settings.py, ``UNSTABLE_STAMPS``),
a PNG is written again without any (addon/render/still.py), and Cycles' times and the TIFF's
date are taken out of EXR, JPEG and TIFF files (addon/image/metadata.py), so
checksum-based pipelines can compare runs. tests/test_still_formats.py checks the pixels.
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
    ("a.exr", "draft"),
    ("a.tif", "final"),
    ("a.jpg", "draft"),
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

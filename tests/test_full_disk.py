"""A write cut short (a full disk) never leaves a truncated image under its final name.

The cut is made by design where no small file system can be mounted: the render process runs
with a file size limit (RLIMIT_FSIZE, SIGXFSZ ignored) of half the image's real size, so its
image write stops part way exactly as on a full disk. Blender (and VTK's PNG writer, which
crops a denoised image) report nothing; the render must end with one line naming the image,
exit code 1, and leave nothing behind. A frame's sidecar that cannot be written is one line
naming it, and no partial sidecar stays.
"""

from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import COLORS, SAMPLE

pytestmark = pytest.mark.render


def render(out: Path, cache: Path, *args: str, limit: int | None = None):
    def limited() -> None:  # in the child, before exec
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    cmd = [sys.executable, "-m", "label_volumes", "render", str(SAMPLE), "--colors", str(COLORS),
           "-o", str(out), "--size", "200", "200", *args]  # fmt: skip
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(cache))
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300,
                          preexec_fn=limited if limit else None)  # fmt: skip


@pytest.mark.parametrize(("name", "preset"), [
    ("still.png", "draft"),  # Blender's PNG writer cut short
    ("still.png", "final"),  # denoised: cropped by VTK's PNG writer, cut short
    ("still.jpg", "draft"),
    ("still.exr", "draft"),
])  # fmt: skip
def test_an_image_cut_short_is_an_error_and_leaves_nothing(tmp_path, name, preset):
    whole = render(tmp_path / "whole" / name, tmp_path / "cache", "--preset", preset)
    assert whole.returncode == 0, whole.stderr  # also fills the cache: the next run only renders
    size = (tmp_path / "whole" / name).stat().st_size
    out = tmp_path / "cut" / name
    out.parent.mkdir()
    cut = render(out, tmp_path / "cache", "--preset", preset, limit=size // 2)
    assert cut.returncode == 1, cut.stdout + cut.stderr
    last = cut.stderr.strip().splitlines()[-1]
    # "the image came out incomplete (...)", or Blender's own reason ("File too large")
    assert last.startswith(f"label-volumes: error: cannot write {out}: "), last
    assert "Traceback" not in cut.stderr and cut.stdout == ""
    assert list(out.parent.iterdir()) == []  # no truncated image, no temporary


def test_a_sidecar_that_cannot_be_written_is_one_line_naming_it(tmp_path, monkeypatch):
    from label_volumes.addon.plan.frames import batch_frames, sidecar_path, write_sidecar
    from label_volumes.addon.plan.values import job_from_values
    from label_volumes.convert.errors import OutputError

    job = job_from_values({"source": SAMPLE, "colors": COLORS, "output": "t_{frame}.png",
                           "turntable": 2}, tmp_path, "test")  # fmt: skip
    frame = batch_frames([job])[0]
    real = Path.write_text

    def full(self, *args, **kw):
        if self.name.endswith(".partial"):
            real(self, "{", encoding="utf-8")  # part of it, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, *args, **kw)

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutputError) as caught:
        write_sidecar(frame)
    assert str(caught.value) == f"cannot write {sidecar_path(frame.path)}: No space left on device"
    assert list(tmp_path.iterdir()) == []  # no partial sidecar

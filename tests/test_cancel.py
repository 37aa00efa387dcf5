"""Ctrl-C and SIGTERM stop a real render process mid-render (addon/render/cancel.py).

Each test starts ``label-volumes render`` of the sample large and slow enough (400 px, 64
samples: about a minute here) to be inside Cycles when the signal comes a second after its
``rendering`` line: it must end within 2 s with exit code 130 (SIGINT) or 143 (SIGTERM), one
line naming the image, and nothing in the output folder but finished images; a rerun of a
stopped turntable renders only the frames not finished.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import COLORS, SAMPLE

pytestmark = pytest.mark.render

STOP_WITHIN_S = 2.0
SLOW = ["--size", "400", "400", "--samples", "64"]


def start(out: Path, cache: Path, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "label_volumes", "render", str(SAMPLE), "--colors", str(COLORS),
           "-o", str(out), *args]  # fmt: skip
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(cache))
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)  # fmt: skip


def wait_for(proc: subprocess.Popen, pattern: str, timeout: float = 120.0) -> list[str]:
    """stderr lines up to the first that matches ``pattern``."""
    lines, end = [], time.monotonic() + timeout
    assert proc.stderr is not None
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line.rstrip("\n"))
        if re.search(pattern, line):
            return lines
    pytest.fail(f"no line matching {pattern!r}: {lines}")


def stop(proc: subprocess.Popen, signum: int) -> tuple[int, float, str]:
    """Send ``signum``; (exit code, seconds it took to exit, the rest of stderr)."""
    sent = time.monotonic()
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    return proc.returncode, time.monotonic() - sent, err


@pytest.mark.parametrize(("signum", "code", "name"), [
    (signal.SIGTERM, 143, "terminated \\(SIGTERM\\)"),
    (signal.SIGINT, 130, "interrupted \\(Ctrl-C\\)"),
])  # fmt: skip
def test_a_signal_stops_a_render_at_once_leaving_nothing(tmp_path, signum, code, name):
    out = tmp_path / "out" / "still.png"
    out.parent.mkdir()
    proc = start(out, tmp_path / "cache", *SLOW)
    wait_for(proc, r"\] rendering ")
    time.sleep(1.0)  # inside Cycles
    returncode, took, err = stop(proc, signum)
    assert returncode == code, err
    assert took < STOP_WITHIN_S, f"stopped {took:.1f} s after the signal"
    assert re.search(rf"^label-volumes: {name} while rendering {re.escape(str(out))}, which "
                     "was not written; 0 images finished", err, re.M), err  # fmt: skip
    assert "Traceback" not in err
    assert list(out.parent.iterdir()) == []  # no image, no hidden temporary, no sidecar


def test_a_stopped_turntable_resumes_at_the_frames_not_finished(tmp_path):
    out = tmp_path / "turn_{frame}.png"
    turn = ["--size", "200", "200", "--samples", "32", "--turntable", "3"]  # ~8 s a frame
    proc = start(out, tmp_path / "cache", *turn)
    wait_for(proc, r"\[2/3\] rendering ")  # frame 0 finished, frame 1 begun
    time.sleep(1.0)
    returncode, took, err = stop(proc, signal.SIGTERM)
    assert returncode == 143 and took < STOP_WITHIN_S, err
    assert re.search(r"while rendering \S+turn_1\.png, which was not written; 1 image finished",
                     err), err  # fmt: skip
    names = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("turn", ".turn")))
    assert names == ["turn_0.png", "turn_0.png.json"]
    again = start(out, tmp_path / "cache", *turn)
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, stderr
    assert re.fullmatch(r"rendered 2 images in [\d.]+ s \(1 already rendered\).*\n", stdout)


def test_workers_stop_with_their_parent(tmp_path):
    out = tmp_path / "turn_{frame}.png"
    proc = start(out, tmp_path / "cache", *SLOW, "--turntable", "4", "--workers", "2")
    wait_for(proc, r"converting|rendering", timeout=120)
    time.sleep(8.0)  # the workers have started rendering
    running = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _is_worker(p, tmp_path)]
    assert len(running) == 2
    returncode, took, err = stop(proc, signal.SIGTERM)
    assert returncode == 143 and took < STOP_WITHIN_S + 1.5, err
    time.sleep(0.5)
    workers = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _is_worker(p, tmp_path)]
    assert workers == []
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith(".turn")]
    assert left == []  # no partial image or sidecar of a frame in flight


def _is_worker(proc: Path, tmp_path: Path) -> bool:
    """Whether /proc/PID is one of this test's worker processes still running."""
    try:
        cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        environ = (proc / "environ").read_bytes()
    except OSError:
        return False
    return "addon.render.workers" in cmdline and str(tmp_path).encode() in environ

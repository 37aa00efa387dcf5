"""One bad subject does not stop a batch: the other jobs render, the failures are listed.

A TOML batch of three ``[[render]]`` jobs whose second source is a truncated MetaImage: the
first and third render, stderr lists the second with its one-line reason, the summary on
stdout counts two images, and the exit code is 1. With ``--fail-fast`` the batch stops at the
second job, as before.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from helpers import COLORS, SAMPLE, run

pytestmark = pytest.mark.render


@pytest.fixture
def batch(tmp_path, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    bad = tmp_path / "truncated.mha"
    data = Path(SAMPLE).read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    toml = tmp_path / "batch.toml"
    jobs = [(SAMPLE, "one.png"), (bad, "two.png"), (SAMPLE, "three.png")]
    toml.write_text(
        f'colors = "{COLORS}"\nsize = [24, 24]\npreset = "draft"\n'
        + "".join(f'\n[[render]]\nsource = "{s}"\noutput = "{o}"\n' for s, o in jobs)
    )
    return toml


def test_a_bad_job_is_listed_and_the_others_render(capsys, batch):
    code, out, err = run(capsys, "render", "--scene", str(batch))
    folder = batch.parent
    assert code == 1, err
    assert (folder / "one.png").is_file() and (folder / "three.png").is_file()
    assert not (folder / "two.png").exists()
    assert out.startswith("rendered 2 images in ")
    lines = err.splitlines()
    assert "label-volumes: error: 1 job of 3 failed, the others rendered:" in lines
    (failure,) = [line for line in lines if line.startswith("  job ")]
    assert failure.startswith("  job 2 (truncated.mha -> two.png) failed: ")
    assert "truncated.mha" in failure.split(" failed: ", 1)[1]  # the reader's own line
    assert "Traceback" not in err


def test_fail_fast_stops_at_the_first_failure(capsys, batch):
    code, out, err = run(capsys, "render", "--scene", str(batch), "--fail-fast")
    folder = batch.parent
    assert code == 1 and out == ""
    assert (folder / "one.png").is_file()
    assert not (folder / "two.png").exists() and not (folder / "three.png").exists()
    assert err.splitlines()[-1].startswith("label-volumes: error: ")
    assert "truncated.mha" in err.splitlines()[-1]


def test_selectors_matching_nothing_are_all_listed_before_any_render(capsys, tmp_path):
    """Jobs 1 and 3 of three name structures their (converted) atlas lacks: both are listed
    at once, each naming its job, with "did you mean", before anything renders (exit 2)."""
    atlas = tmp_path / "atlas"
    code, _, err = run(capsys, "convert", str(SAMPLE), "--colors", str(COLORS), "-o", str(atlas))
    assert code == 0, err
    toml = tmp_path / "batch.toml"
    jobs = [("one.png", "left_cortx"), ("two.png", "left_*"), ("three.png", "nothing")]
    toml.write_text(
        f'source = "{atlas}"\nsize = [24, 24]\npreset = "draft"\n'
        + "".join(
            f'\n[[render]]\noutput = "{o}"\nstructure = {{ "{s}" = "hidden" }}\n' for o, s in jobs
        )
    )
    code, out, err = run(capsys, "render", "--scene", str(toml))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert lines[0] == "label-volumes: error: 2 selectors match no structure:"
    assert lines[1].startswith("  job 1 (atlas -> one.png): --structure 'left_cortx' matches no "
                               "structure; did you mean 'left_cerebral_cortex'")  # fmt: skip
    assert lines[2] == "  job 3 (atlas -> three.png): --structure 'nothing' matches no structure"
    assert not list(tmp_path.glob("*.png"))


def converted(atlas: Path) -> Path:
    """The sample converted into the folder ``atlas`` by the command, in a process."""
    cmd = [sys.executable, "-m", "label_volumes", "convert", str(SAMPLE), "--colors",
           str(COLORS), "-o", str(atlas)]  # fmt: skip
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    return atlas


@pytest.mark.farm
@pytest.mark.parametrize("way", [("--workers", "2"), ("--dask", "local:2")])
@pytest.mark.parametrize("bad", ["truncated source", "damaged atlas"])
def test_worker_processes_and_dask_go_on_past_a_bad_job(tmp_path, monkeypatch, way, bad):
    """The same batch with ``--workers 2`` or on a Dask LocalCluster: a source that cannot be
    converted (found in the parent, before any worker starts) or an atlas whose grid file is
    damaged (found in the worker process building job 2's scene) fails job 2 alone; jobs 1
    and 3 render, the failure is listed once, exit code 1."""
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    good = converted(tmp_path / "good")
    if bad == "truncated source":
        broken = tmp_path / "truncated.mha"
        data = Path(SAMPLE).read_bytes()
        broken.write_bytes(data[: len(data) // 2])
    else:
        broken = converted(tmp_path / "damaged")
        grid = sorted((broken / "structures").glob("*.vdb"))[0]
        grid.write_bytes(grid.read_bytes()[:200])
    toml = tmp_path / "batch.toml"
    jobs = [(good, "one.png"), (broken, "two.png"), (good, "three.png")]
    colors = {s: f'colors = "{COLORS}"\n' if s.is_file() else "" for s, _ in jobs}
    toml.write_text(
        'size = [24, 24]\npreset = "draft"\n'
        + "".join(f'\n[[render]]\nsource = "{s}"\noutput = "{o}"\n{colors[s]}' for s, o in jobs)
    )
    cmd = [sys.executable, "-m", "label_volumes", "render", "--scene", str(toml), *way]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert (tmp_path / "one.png").is_file() and (tmp_path / "three.png").is_file()
    assert not (tmp_path / "two.png").exists()
    assert proc.stdout.startswith("rendered 2 images in "), proc.stdout
    lines = proc.stderr.splitlines()
    assert "label-volumes: error: 1 job of 3 failed, the others rendered:" in lines
    (failure,) = [line for line in lines if line.startswith("  job ")]
    assert failure.startswith(f"  job 2 ({broken.name} -> two.png) failed: {broken}"), failure
    assert "Traceback" not in proc.stderr

"""One 6-frame clip sweep of the sample (32 px, draft) rendered every way the command offers:
serially, as two shards, with --workers 2 and on a Dask LocalCluster of 2 worker processes
(one of them killed mid-run): the same PNGs every time, a movie that decodes to the frames,
and reruns that render nothing new."""

from __future__ import annotations

import itertools
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import COLORS, SAMPLE, read_png, run

SCENE = f"""
source = "{SAMPLE}"
colors = "{COLORS}"
size = [32, 32]
preset = "draft"
[[render]]
output = "sweep_{{frame:02d}}.png"
frames = 6
movie = "sweep.mp4"
fps = 12
clip_plane_path = [{{frame = 0, plane = [-50, 0, 0, 1, 0, 0]}},
                   {{frame = 5, plane = [5, 0, 0, 1, 0, 0]}}]
"""
NAMES = [f"sweep_{n:02d}.png" for n in range(6)]
SUMMARY = re.compile(r"rendered (\d+) images? in \d+\.\d s(?: \((\d+) already rendered\))?(.*)")


def render(folder: Path, *options: str) -> tuple[list[str], str]:
    """``label-volumes render --scene folder/sweep.toml OPTIONS`` in a new process: the
    images rendered (from the progress lines, their number checked against the summary
    line), sorted, and stderr."""
    (folder / "sweep.toml").write_text(SCENE)
    proc = subprocess.run(
        [sys.executable, "-m", "label_volumes", "render", "--scene", str(folder / "sweep.toml"),
         *options],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    summary = SUMMARY.fullmatch(lines[0]) if len(lines) == 1 else None
    assert summary, proc.stdout
    images = re.findall(r"^\[\d+/\d+\] render(?:ing|ed) \S*(sweep_\d\d\.png)", proc.stderr, re.M)
    assert len(images) == int(summary[1]) == len(set(images))
    return sorted(images), proc.stderr


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> Path:
    """The sweep rendered serially, with its movie: the reference of every other way."""
    folder = tmp_path_factory.mktemp("serial")
    render(folder)
    return folder


def lines(err: str) -> list[str]:
    """stderr's lines (a message must be a whole line, not part of another)."""
    return err.splitlines()


def max_diff(a: Path, b: Path) -> int:
    """The largest difference of two PNGs in 8-bit levels, any channel."""
    return int(np.abs(read_png(a).astype(int) - read_png(b).astype(int)).max())


def assert_same_frames(folder: Path, reference: Path) -> None:
    assert sorted(p.name for p in folder.glob("sweep_*.png")) == NAMES
    assert max(max_diff(folder / n, reference / n) for n in NAMES) <= 1  # within 1/255


@pytest.mark.render
def test_the_sweep_moves_and_its_movie_decodes(serial):
    import av

    coloured = [(np.abs(read_png(serial / n).astype(int) - 255).sum(-1) > 30).mean() for n in NAMES]
    assert coloured[0] > 0.15 and coloured[-1] < 0.1  # the plane cuts away more and more
    assert all(a >= b for a, b in itertools.pairwise(coloured))
    with av.open(str(serial / "sweep.mp4")) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert (stream.codec_context.name, stream.average_rate) == ("h264", 12)
    assert len(frames) == 6 and frames[0].shape == (32, 32, 3)
    # the movie shows the frames in order (within H.264's loss)
    for n, picture in enumerate(frames):
        errors = [np.abs(picture.astype(int) - read_png(serial / m)[..., :3]).mean() for m in NAMES]
        assert errors[n] == min(errors)
    assert all((serial / f"{n}.json").is_file() for n in NAMES)


@pytest.mark.render
def test_a_rerun_renders_nothing_new(serial, tmp_path):
    folder = tmp_path / "again"
    shutil.copytree(serial, folder)
    before = {p.name: p.stat().st_mtime_ns for p in folder.glob("sweep?[!t]*")}
    images, _ = render(folder)
    assert images == []
    assert {p.name: p.stat().st_mtime_ns for p in folder.glob("sweep?[!t]*")} == before
    # a new frame rate re-assembles the movie from the same frames, rendering none
    images, err = render(folder, "--fps", "10")
    assert images == [] and f"assembling {folder}/sweep.mp4 (6 frames, 10 fps)" in lines(err)
    import av

    with av.open(str(folder / "sweep.mp4")) as container:
        assert container.streams.video[0].average_rate == 10
    assert all((folder / n).stat().st_mtime_ns == before[n] for n in NAMES)
    images, err = render(folder, "--rerender", "--frames", "4-5")
    assert images == NAMES[4:]
    # the movie holds the new frames (at the scene's 12 fps again)
    assert f"assembling {folder}/sweep.mp4 (6 frames, 12 fps)" in lines(err)


@pytest.mark.render
def test_shards_render_disjoint_parts_of_the_same_frames(serial, tmp_path):
    first, err_first = render(tmp_path, "--shard", "1/2")
    assert f"movie {tmp_path}/sweep.mp4: not assembled yet, 3 of its frames still to render" in (
        lines(err_first)
    )
    assert not any(line.startswith("assembling") for line in lines(err_first))
    assert not (tmp_path / "sweep.mp4").exists()
    second, err_second = render(tmp_path, "--shard", "2/2")
    assert first == NAMES[:3] and second == NAMES[3:]  # disjoint, and together all six
    assert f"assembling {tmp_path}/sweep.mp4 (6 frames, 12 fps)" in lines(err_second)
    assert (tmp_path / "sweep.mp4").stat().st_size > 0
    assert_same_frames(tmp_path, serial)


@pytest.mark.render
@pytest.mark.farm
def test_two_worker_processes_render_the_same_frames(serial, tmp_path):
    images, err = render(tmp_path, "--workers", "2")
    assert sorted(images) == NAMES
    assert "(worker 1)" in err and "(worker 2)" in err
    assert len(re.findall(r"^\[\d/6\] rendered ", err, re.M)) == 6
    assert_same_frames(tmp_path, serial)


@pytest.mark.render
@pytest.mark.farm
def test_a_dask_local_cluster_renders_the_same_frames_despite_a_killed_worker(serial, tmp_path):
    """Two worker processes, one task a frame; the worker busy with a task when the first
    image appears is killed (SIGKILL): its task is retried elsewhere, every frame is there."""
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                     memory_limit=0) as cluster,
        Client(cluster) as client,
    ):  # fmt: skip
        pids = client.run(os.getpid)
        killed: list[int] = []

        def kill_a_busy_worker() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not killed:
                if any(tmp_path.glob("sweep_*.png")):
                    busy = [w for w, tasks in client.processing().items() if tasks and w in pids]
                    if busy:
                        os.kill(pids[busy[0]], signal.SIGKILL)
                        killed.append(pids[busy[0]])
                time.sleep(0.02)

        killer = threading.Thread(target=kill_a_busy_worker)
        killer.start()
        images, err = render(tmp_path, "--dask", cluster.scheduler_address, "--task-frames", "1")
        killer.join()
        assert killed, "no worker was busy to be killed"
        client.wait_for_workers(2, timeout=60)
        assert killed[0] not in client.run(os.getpid).values()  # the nanny started a new one
    assert sorted(images) == NAMES
    assert len(re.findall(r"^\[\d/6\] rendered .* \(dask\)$", err, re.M)) == 6
    assert_same_frames(tmp_path, serial)
    assert (tmp_path / "sweep.mp4").stat().st_size > 0


@pytest.mark.render
@pytest.mark.farm
def converted_sample(atlas: Path) -> Path:
    """The sample converted into the folder ``atlas`` (by the command, in a process)."""
    cmd = [sys.executable, "-m", "label_volumes", "convert", str(SAMPLE), "--colors",
           str(COLORS), "-o", str(atlas)]  # fmt: skip
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    return atlas


def sweep_of(atlas: Path, extra: str = "") -> list[str]:
    """The command rendering the sweep of the converted ``atlas`` (its TOML, with ``extra``
    lines, written beside it)."""
    scene = SCENE.replace(f'source = "{SAMPLE}"\ncolors = "{COLORS}"', f'source = "{atlas}"')
    toml = atlas.parent / "sweep.toml"
    toml.write_text(scene + extra + "\n")
    return [sys.executable, "-m", "label_volumes", "render", "--scene", str(toml)]


def test_a_selector_matching_nothing_is_refused_before_any_render(tmp_path):
    """A structure selector that matches nothing in an atlas known before the render (a
    converted folder; a label field in the cache) is refused before any process renders, in
    one line, exit code 2, whichever way the batch runs."""
    base = sweep_of(converted_sample(tmp_path / "atlas"), 'structure = { "nomatch" = "hidden" }')
    for options in ((), ("--workers", "2"), ("--dask", "local:1")):
        proc = subprocess.run([*base, *options], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip() == (
            "label-volumes: error: --structure 'nomatch' matches no structure"
        )
    assert not list(tmp_path.glob("*.png"))


def test_an_error_in_a_worker_ends_the_run_with_its_message_and_code(tmp_path):
    """An atlas whose grid file is damaged (cut short: OpenVDB would hang on it, taking all
    memory) is refused from its size while the scene is built: in a worker process or a Dask
    task as in one process, one line and its exit code (1: bad input; the task is not
    retried: it would fail the same way)."""
    atlas = converted_sample(tmp_path / "atlas")
    damaged = sorted((atlas / "structures").glob("*.vdb"))[0]
    damaged.write_bytes(damaged.read_bytes()[:200])
    base = sweep_of(atlas)
    for options, prefix in (
        ((), ""), (("--workers", "2"), r"worker \d: "), (("--dask", "local:1"), "a Dask task: "),
    ):  # fmt: skip
        proc = subprocess.run([*base, *options], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 1, proc.stderr
        last = proc.stderr.strip().splitlines()[-1]
        assert re.fullmatch(
            f"label-volumes: error: {prefix}{re.escape(str(damaged))} is damaged: 200 bytes, "
            r"where atlas.json records \d+ bytes \(convert the atlas again\)",
            last,
        ), proc.stderr
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.render
def test_a_transparent_film_makes_a_movie_over_black(tmp_path, capsys):
    import av

    code, out, err = run(
        capsys, "render", SAMPLE, "--colors", COLORS, "-o", str(tmp_path / "t.png"),
        "--size", "32", "32", "--preset", "draft", "--transparent", "--turntable", "2",
        "--movie", str(tmp_path / "t.mp4"), "--fps", "5",
    )  # fmt: skip
    assert code == 0, err
    assert out.startswith("rendered 2 images in ") and out.rstrip().endswith(
        f"movie {tmp_path}/t.mp4"
    )
    with av.open(str(tmp_path / "t.mp4")) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert stream.average_rate == 5
    assert len(frames) == 2
    assert frames[0][0, 0].max() <= 4 and frames[0].max() > 100  # black film, coloured atlas

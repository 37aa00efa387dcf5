"""The render cache: its cap (least recently used first, never the folder just made), its age
rule, and ``label-volumes cache list|clear``. No bpy: the cache lives in convert/cache.py."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from label_volumes.convert import cache
from label_volumes.convert.errors import ArgumentError

from helpers import SAMPLE_COLORS, SAMPLE_LABELS, run

DAY = 24 * 3600.0


@pytest.fixture
def root(tmp_path, monkeypatch) -> Path:
    """An empty cache root in tmp_path, with the default cap."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_ENV, str(folder))
    monkeypatch.delenv(cache.CAP_ENV, raising=False)
    return folder


def fake_atlas(root: Path, name: str, size: int, days_ago: float) -> Path:
    """A cache folder of ``size`` bytes of grids plus its manifest, last used ``days_ago``."""
    folder = root / name
    (folder / "structures").mkdir(parents=True)
    (folder / "structures" / "1_x.vdb").write_bytes(b"\0" * size)
    manifest = {"schema_version": 2, "source": {"path": f"/data/{name}.mha", "sha256": ""}}
    (folder / "atlas.json").write_text(json.dumps(manifest))
    stamp = time.time() - days_ago * DAY
    os.utime(folder, (stamp, stamp))
    return folder


def test_the_cap_removes_least_recently_used_first_and_keeps_what_is_asked(root):
    a = fake_atlas(root, "a", 1000, days_ago=3)
    fake_atlas(root, "b", 1000, days_ago=2)
    c = fake_atlas(root, "c", 1000, days_ago=1)
    manifest_size = (a / "atlas.json").stat().st_size
    assert [e.folder.name for e in cache.entries()] == ["c", "b", "a"]
    assert cache.entries()[0].bytes == 1000 + manifest_size
    assert cache.entries()[0].source == "/data/c.mha"
    removed = cache.prune(limit=2 * (1000 + manifest_size), keep=[a])
    assert [e.folder.name for e in removed] == ["b"]  # a is kept although it is older
    assert sorted(p.name for p in root.iterdir()) == ["a", "c"]
    assert [e.folder.name for e in cache.prune(limit=0, keep=[c])] == ["a"]
    assert sorted(p.name for p in root.iterdir()) == ["c"]


def test_a_cached_conversion_applies_the_cap_but_never_to_the_folder_it_made(root, monkeypatch):
    monkeypatch.setenv(cache.CAP_ENV, "0.000001")  # 1 kB: not even one atlas fits
    old = fake_atlas(root, "old", 10, days_ago=30)
    first = cache.cached_conversion(SAMPLE_LABELS)
    assert not old.exists()
    assert [e.folder for e in cache.entries()] == [first]
    second = cache.cached_conversion(SAMPLE_LABELS, SAMPLE_COLORS)
    assert [e.folder for e in cache.entries()] == [second]


def test_using_a_cached_atlas_counts_as_a_use(root):
    folder = cache.cached_conversion(SAMPLE_LABELS)
    stamp = time.time() - 10 * DAY
    os.utime(folder, (stamp, stamp))
    assert cache.cached_conversion(SAMPLE_LABELS) == folder  # a hit: no conversion
    assert cache.entries()[0].last_used > time.time() - 60


@pytest.mark.render
def test_a_render_of_a_cached_field_counts_as_a_use(root, capsys, tmp_path):
    """``render FIELD`` records the cache hit, so --older-than 30 keeps an atlas rendered now."""
    args = ["render", str(SAMPLE_LABELS), "--colors", str(SAMPLE_COLORS), "--size", "16", "16",
            "--preset", "draft", "-o"]  # fmt: skip
    code, _, err = run(capsys, *args, str(tmp_path / "a.png"))
    assert code == 0, err
    (entry,) = cache.entries()
    stamp = time.time() - 40 * DAY
    os.utime(entry.folder, (stamp, stamp))
    code, _, err = run(capsys, *args, str(tmp_path / "b.png"))
    assert code == 0 and "converting" not in err, err  # a hit
    assert cache.entries()[0].last_used > time.time() - 60
    (grids,) = (root / "combined").glob("*.vdb")  # the render's combined volume
    os.utime(grids, (stamp, stamp))  # not used for 40 days
    code, _, err = run(capsys, "cache", "clear", "--older-than", "30")
    assert code == 0, err
    assert [e.folder for e in cache.entries()] == [entry.folder]
    assert not grids.exists()


def test_the_cap_comes_from_the_environment(root, monkeypatch):
    assert cache.max_bytes() == int(cache.DEFAULT_MAX_GB * 1e9)
    monkeypatch.setenv(cache.CAP_ENV, "0.5")
    assert cache.max_bytes() == 500_000_000
    monkeypatch.setenv(cache.CAP_ENV, "0")
    assert cache.max_bytes() is None
    for bad in ("lots", "-1", "nan"):
        monkeypatch.setenv(cache.CAP_ENV, bad)
        with pytest.raises(ArgumentError, match=rf"\$LABEL_VOLUMES_CACHE_MAX_GB: '{bad}' is not"):
            cache.max_bytes()


def test_a_bad_cap_is_refused_before_converting(root, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv(cache.CAP_ENV, "lots")
    code, _, err = run(capsys, "render", str(SAMPLE_LABELS), "--colors", str(SAMPLE_COLORS),
                       "-o", str(tmp_path / "x.png"), "--size", "16", "16")  # fmt: skip
    assert code == 2
    assert err.strip() == (
        "label-volumes: error: $LABEL_VOLUMES_CACHE_MAX_GB: 'lots' is not a size in GB "
        "(0 turns the cap off)"
    )
    assert not root.exists() or not any(root.iterdir())  # nothing converted


def test_clear_removes_atlases_and_old_leftovers_only(root):
    fake_atlas(root, "recent", 10, days_ago=1)
    fake_atlas(root, "stale", 10, days_ago=40)
    (root / "notes.txt").write_text("not ours")
    (root / "other").mkdir()  # a folder without atlas.json: not ours either
    running = root / ".x-1.partial-abc"  # a conversion still running: young, kept
    running.mkdir()
    crashed = root / ".y-2.partial-def"
    crashed.mkdir()
    stamp = time.time() - 2 * DAY
    os.utime(crashed, (stamp, stamp))
    assert [e.folder.name for e in cache.clear(older_than_days=30)] == [crashed.name, "stale"]
    assert sorted(p.name for p in root.iterdir()) == [running.name, "notes.txt", "other", "recent"]
    assert [e.folder.name for e in cache.clear()] == ["recent"]
    assert sorted(p.name for p in root.iterdir()) == [running.name, "notes.txt", "other"]


def test_cache_list_and_clear_from_the_command_line(root, capsys):
    code, out, _ = run(capsys, "cache", "list")
    assert code == 0
    assert out == f"0 atlases, 0.0 MB in {root} (cap 5 GB, $LABEL_VOLUMES_CACHE_MAX_GB)\n"
    folder = cache.cached_conversion(SAMPLE_LABELS)
    fake_atlas(root, "stale", 2_000_000, days_ago=10)
    code, out, _ = run(capsys, "cache", "list")
    assert code == 0
    header, newest, stale, total = out.splitlines()
    assert header.split() == ["FOLDER", "SIZE", "LAST", "USE", "SOURCE"]
    assert newest.startswith(folder.name) and newest.endswith(str(SAMPLE_LABELS.resolve()))
    assert " 0.6 MB  " in newest
    assert stale.startswith("stale") and " 2.0 MB  " in stale and stale.endswith("/data/stale.mha")
    assert total == f"2 atlases, 2.6 MB in {root} (cap 5 GB, $LABEL_VOLUMES_CACHE_MAX_GB)"
    code, out, _ = run(capsys, "cache", "clear", "--older-than", "7")
    assert (code, out) == (0, f"removed 1 atlas (2.0 MB) from {root}\n")
    code, out, _ = run(capsys, "cache", "clear")
    assert (code, out) == (0, f"removed 1 atlas (0.6 MB) from {root}\n")
    assert list(root.iterdir()) == []


@pytest.mark.parametrize("days", ["nan", "-1", "inf"])
def test_bad_age_is_an_argument_error(root, capsys, days):
    fake_atlas(root, "kept", 10, days_ago=100)
    code, _, err = run(capsys, "cache", "clear", "--older-than", days)
    assert code == 2
    assert (
        err == f"label-volumes: error: --older-than {float(days):g}: give a number of days >= 0\n"
    )
    assert [p.name for p in root.iterdir()] == ["kept"]


@pytest.mark.render
def test_two_renders_of_one_new_field_at_once_convert_it_once(root, tmp_path):
    """Two processes render one label field not yet in the cache at the same moment: one
    converts, the other waits for it (a lock per cache folder) and uses its folder; neither
    replaces the folder the other loads (which once failed 1 run in about 45)."""
    import subprocess
    import sys

    import numpy as np
    import SimpleITK as sitk

    rng = np.random.default_rng(5)
    labels = rng.integers(0, 40, (20, 20, 20)).repeat(8, 0).repeat(8, 1).repeat(8, 2)
    field = tmp_path / "big.mha"  # 160^3, 39 labels: its conversion takes a while
    sitk.WriteImage(sitk.GetImageFromArray(labels.astype(np.uint8)), str(field))
    cmd = [sys.executable, "-m", "label_volumes", "render", str(field), "--size", "16", "16",
           "--preset", "draft", "--opacity", "0.05", "-o"]  # fmt: skip
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(root))
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, "env": env}
    procs = [subprocess.Popen([*cmd, str(tmp_path / f"{n}.png")], **pipes) for n in (1, 2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    said = [err.count("converting big.mha into the cache") for _, err in results]
    assert sorted(said) == [0, 1]  # converted once; the other found it done
    assert len(cache.entries()) == 1
    assert not [p for p in root.iterdir() if ".partial-" in p.name or ".old-" in p.name]

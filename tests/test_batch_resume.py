"""A rerun of a TOML batch of stills skips the images already rendered with the same settings
(issue 19), as animations skip their finished frames; a changed job renders again, and
``--rerender`` renders everything. The command line's single still always renders."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import COLORS, SAMPLE, run

pytestmark = pytest.mark.render


def _batch(tmp_path: Path, opacity: float = 0.3) -> Path:
    scene = tmp_path / "batch.toml"
    scene.write_text(
        f'source = "{SAMPLE}"\ncolors = "{COLORS}"\nsize = [48, 48]\npreset = "draft"\n\n'
        f'[[render]]\noutput = "a.png"\n\n[[render]]\noutput = "b.png"\nopacity = {opacity}\n'
    )
    return scene


def test_a_rerun_of_a_batch_of_stills_skips_what_is_done(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    scene = _batch(tmp_path)
    code, out, err = run(capsys, "render", "--scene", str(scene))
    assert code == 0, err
    assert "rendered 2 images" in out
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert (tmp_path / "a.png.json").is_file() and (tmp_path / "b.png.json").is_file()
    stamps = {p: p.stat().st_mtime_ns for p in (a, b)}
    code, out, err = run(capsys, "render", "--scene", str(scene))
    assert code == 0, err
    assert "rendered 0 images" in out and "(2 already rendered)" in out
    assert {p: p.stat().st_mtime_ns for p in (a, b)} == stamps  # not written again
    _batch(tmp_path, opacity=0.6)  # job 2 changed: only it renders again
    code, out, err = run(capsys, "render", "--scene", str(scene))
    assert code == 0 and "rendered 1 image" in out and "(1 already rendered)" in out
    assert a.stat().st_mtime_ns == stamps[a] and b.stat().st_mtime_ns != stamps[b]
    code, out, err = run(capsys, "render", "--scene", str(scene), "--rerender")
    assert code == 0 and "rendered 2 images" in out
    assert a.stat().st_mtime_ns != stamps[a]


def test_a_still_of_the_command_line_renders_every_time(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    out_png = tmp_path / "one.png"
    args = ("render", SAMPLE, "--colors", COLORS, "--size", "48", "48", "--preset", "draft",
            "-o", str(out_png))  # fmt: skip
    for _ in range(2):
        code, out, err = run(capsys, *args)
        assert code == 0 and "rendered 1 image" in out, err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "cache") == ["one.png"]

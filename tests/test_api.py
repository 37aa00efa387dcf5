"""The Python API (label_volumes.api): the README's example run as written, bpy-free imports,
errors as the package's own, and the command line going through it."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from label_volumes import api
from label_volumes.convert.errors import ArgumentError, InputError

from helpers import COLORS, DATA, ROOT, SAMPLE, read_png, run


def readme_example() -> str:
    """The first ```python block of the README's ``## Python API`` section."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"^```python\n(.*?)^```$", section, re.M | re.S)
    assert match, "no python block in the README's Python API section"
    return match[1]


@pytest.mark.render
def test_the_readme_example_runs_as_written(tmp_path):
    """The example, unchanged, from a folder laid out like the repository root (data/)."""
    (tmp_path / "data").symlink_to(DATA, target_is_directory=True)
    script = tmp_path / "example.py"
    script.write_text(readme_example(), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "build/api/atlas/atlas.json").read_text(encoding="utf-8"))
    count = re.search(r"^(\d+) structures", proc.stdout, re.M)
    assert count, proc.stdout
    assert int(count[1]) == len(manifest["structures"]) == 12
    image = tmp_path / "build/api/sample.png"
    assert str(image) in proc.stdout  # the returned list of images
    assert re.search(r"^rendered 1 image in \d+\.\d s", proc.stdout, re.M)  # say=print
    pixels = read_png(image)
    assert pixels.shape[:2] == (64, 64)
    rgb = pixels[..., :3].astype(int)
    inside = np.abs(rgb - rgb[0, 0]).sum(-1) > 30  # differs from the corner's background
    assert 0.05 < inside.mean() < 0.95


def test_importing_the_api_imports_no_bpy():
    code = "import sys, label_volumes.api; print('bpy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=99)
    # the answer is the last line (Blender 5.2 may print "Using OCIO=..." first)
    assert proc.returncode == 0 and proc.stdout.strip().splitlines()[-1] == "False", proc.stderr


def test_convert_read_atlas_and_mesh_without_bpy(tmp_path):
    """In a fresh process: convert, read back, mesh; bpy never imported."""
    code = f"""
import sys
from label_volumes import api
lines = []
m = api.convert({SAMPLE!r}, {str(tmp_path / "a")!r}, colors={COLORS!r}, labels=[2, 3],
                smooth=0, half=True, summary=lines.append)
assert api.read_atlas({str(tmp_path / "a")!r}) == m
r = api.mesh({SAMPLE!r}, {str(tmp_path / "m.glb")!r}, labels="2-3", mesh_smoothing=0)
print([s.label for s in m.structures], m.half_float, m.smooth_sigma_voxels, r.structures)
print(lines[0].startswith("wrote 2 structures"), r.summary().startswith("wrote 2 meshes"))
print('bpy' in sys.modules)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-3:] == ["[2, 3] True 0.0 2", "True True", "False"]
    assert (tmp_path / "m.glb").stat().st_size > 1000


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"size": (64,)}, "render(): size must be two whole numbers, got (64,)"),
        ({"preset": "fast"}, "render(): preset must be one of draft, final, got 'fast'"),
        ({"colour": "red"}, "render(): unknown key 'colour' (did you mean 'colors'?)"),
        ({"opacity": 2.0}, "render(): --opacity must be in 0..1, got 2.0"),
        ({"transparent": "no"}, "render(): transparent must be true or false, got 'no'"),
        ({"view": "superior", "camera_position": (0, 0, 100)},
         "render(): --view superior and --camera-position exclude each other"),
    ],
)  # fmt: skip
def test_bad_render_options_raise_argument_errors(tmp_path, options, message):
    with pytest.raises(ArgumentError) as caught:
        api.render(SAMPLE, tmp_path / "x.png", **options)
    assert str(caught.value) == message
    assert not (tmp_path / "x.png").exists()


SMOOTH_RANGE = "give 0 (hard edges) or a sigma in voxels up to 10"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"smooth": float("nan")}, f"--smooth nan: {SMOOTH_RANGE}"),
        ({"smooth": -1}, f"--smooth -1: {SMOOTH_RANGE}"),
        ({"labels": "1,abc"}, "--labels: 'abc' is not a label or a range like 10-20"),
        ({"labels": [0, 4]}, "--labels: 0 is the background, not a structure"),
        ({"labels": [2, "x"]}, "labels must be text like 1,4,10-20 or whole numbers, got [2, 'x']"),
        ({"meshes": "fbx"}, "mesh format 'fbx' is not one of glb, ply, stl, obj"),
    ],
)  # fmt: skip
def test_bad_convert_options_raise_argument_errors(tmp_path, options, message):
    with pytest.raises(ArgumentError) as caught:
        api.convert(SAMPLE, tmp_path / "out", **options)
    assert str(caught.value) == message
    assert not (tmp_path / "out").exists()


def test_empty_paths_are_refused(tmp_path):
    with pytest.raises(ArgumentError, match=r"^output must be a file or folder name, got ''$"):
        api.convert(SAMPLE, "")
    with pytest.raises(ArgumentError, match=r"^render\(\): output must be a file name, got ''$"):
        api.render(SAMPLE, "")


def test_a_missing_source_raises_input_error(tmp_path):
    missing = tmp_path / "none.mha"
    with pytest.raises(InputError) as caught:
        api.render(missing, tmp_path / "x.png")
    assert str(caught.value) == f"source not found: {missing}"
    with pytest.raises(InputError, match=r"none\.mha: no such file$"):
        api.convert(missing, tmp_path / "out")
    with pytest.raises(InputError, match=r"^not a converted atlas folder"):
        api.read_atlas(tmp_path)
    with pytest.raises(InputError, match="not found"):
        api.load(missing)
    assert not (tmp_path / "out").exists()


def test_load_builds_the_atlas_in_blender(blender, tmp_path):
    manifest = api.convert(SAMPLE, tmp_path / "a", colors=COLORS)
    atlas = api.load(tmp_path / "a", name="sample", opacity=0.5, shading="lit")
    assert atlas.name == "sample" and atlas.manifest == manifest
    assert sorted(atlas.structures) == sorted(s.label for s in manifest.structures)
    assert len(blender.data.volumes) == len(manifest.structures)
    with pytest.raises(ArgumentError, match=r"^load\(\): colors applies to a label field"):
        api.load(tmp_path / "a", colors=COLORS)
    with pytest.raises(ArgumentError, match=r"^load\(\): shading must be one of emission, lit"):
        api.load(tmp_path / "a", shading="flat")
    with pytest.raises(ArgumentError, match=r"^load\(\): opacity must be in 0\.\.1, got 2$"):
        api.load(tmp_path / "a", opacity=2)


def test_the_command_line_converts_and_meshes_through_the_api(tmp_path, capsys, monkeypatch):
    """One path: `convert` and `mesh` call api.convert and api.mesh (output unchanged)."""
    calls = []
    for name in ("convert", "mesh"):
        real = getattr(api, name)
        monkeypatch.setattr(
            api, name, lambda *a, _f=real, _n=name, **k: calls.append(_n) or _f(*a, **k)
        )
    code, out, _ = run(capsys, "convert", SAMPLE, "--labels", "2", "-o", str(tmp_path / "a"))
    assert code == 0 and out.startswith("wrote 1 structures, ")
    code, out, err = run(capsys, "mesh", SAMPLE, "--labels", "2", "-o", str(tmp_path / "m.glb"))
    assert code == 0 and out.startswith("wrote 1 meshes, ") and "meshes: " in err
    assert calls == ["convert", "mesh"]

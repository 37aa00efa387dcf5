"""Render batches end to end: each job its own scene, saved scenes ready to edit, quiet output,
the user's own world and Cycles settings kept by *Render*, and the modules' import structure."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest
from test_render_cli import CUBE_CAMERA, make_cube

import helpers
from helpers import COLORS, SAMPLE, read_png, run, sky_world

addon = helpers.addon  # the add-on registered, with a private atlas cache


@pytest.fixture
def cube_field(tmp_path):
    """A 40 mm red cube centred at (10, 20, 30) mm (see test_render_cli.make_cube)."""
    return make_cube(tmp_path)


def _diff(a, b) -> int:
    return int(np.abs(read_png(a).astype(int) - read_png(b).astype(int)).max())


@pytest.mark.render
def test_each_batch_job_renders_and_saves_its_own_atlas(blender, tmp_path, capsys, cube_field):
    """The second [[render]] also showed the first one's atlas (54/255 off the same job alone)
    and its --save-blend held both collections."""
    cube, red = cube_field
    second = f'source = "{SAMPLE}"\ncolors = "{COLORS}"\noutput = "{{out}}"\n'
    batch = tmp_path / "batch.toml"
    batch.write_text(
        f'size = [48, 48]\npreset = "draft"\n[[render]]\nsource = "{cube}"\ncolors = "{red}"\n'
        'output = "first.png"\nopacity = 1.0\n[[render]]\n'
        + second.format(out="second.png")
        + 'save_blend = "second.blend"\n'
    )
    alone = tmp_path / "alone.toml"
    alone.write_text(
        'size = [48, 48]\npreset = "draft"\n[[render]]\n' + second.format(out="alone.png")
    )
    for scene in (batch, alone):
        code, _, err = run(capsys, "render", "--scene", str(scene))
        assert code == 0, err
    assert _diff(tmp_path / "second.png", tmp_path / "alone.png") <= 1
    blender.ops.wm.open_mainfile(filepath=str(tmp_path / "second.blend"))
    atlases = [c.name for c in blender.data.collections]
    assert atlases == ["sample_labels"]
    assert "cube" not in {v.name for v in blender.data.volumes}


@pytest.mark.render
def test_saved_scene_opens_ready_to_edit_and_renders_the_same(addon, tmp_path, capsys, cube_field):
    """A --save-blend file had no panel state (atlas None, empty list) and *Render* in it gave
    800x800 RGB instead of the command's size and film."""
    bpy = addon
    cube, red = cube_field
    cli_png, blend = tmp_path / "cli.png", tmp_path / "saved" / "cube.blend"
    code, _, err = run(
        capsys, "render", str(cube), "--colors", str(red), "-o", str(cli_png), "--size", "40",
        "32", "--preset", "draft", "--samples", "2", "--transparent", "--opacity", "0.5",
        "--structure", "cube=#20a040", "--save-blend", str(blend), *CUBE_CAMERA,
    )  # fmt: skip
    assert code == 0, err
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    state = scene.label_volumes
    root = state.atlas
    assert root is not None and root.name == "cube root"
    items = list(root.label_volumes.structures)
    assert [(i.label, i.name) for i in items] == [(7, "cube")]
    assert tuple(items[0].color) == pytest.approx((0x20 / 255, 0xA0 / 255, 0x40 / 255))
    assert items[0].opacity == pytest.approx(0.5)
    assert (tuple(state.render_size), state.render_preset, state.transparent) == (
        (40, 32),
        "draft",
        True,
    )
    assert state.render_path == str(cli_png)
    again = tmp_path / "again.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(again)) == {"FINISHED"}
    assert scene.cycles.samples == 2  # the command's --samples, kept
    assert read_png(again).shape == read_png(cli_png).shape == (32, 40, 4)
    assert _diff(again, cli_png) <= 1
    assert read_png(cli_png)[16, 20, 3] > 200 and read_png(cli_png)[0, 0, 3] == 0


def test_render_prints_progress_and_one_summary_line(tmp_path, cube_field):
    """Every render printed Blender's "Saved: '.../.x.partial.png'"; a label field converted
    for seconds without a word. Blender's output now shows only with --verbose."""
    cube, red = cube_field
    env = {**os.environ, "LABEL_VOLUMES_CACHE": str(tmp_path / "cache")}
    out, blend = tmp_path / "x.png", tmp_path / "x.blend"
    cmd = [sys.executable, "-m", "label_volumes", "render", str(cube), "--colors", str(red),
           "-o", str(out), "--size", "32", "32", "--preset", "draft",
           "--save-blend", str(blend)]  # fmt: skip
    quiet = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert quiet.returncode == 0, quiet.stderr
    # not also Blender's 'Info: Saved as "x.blend"' (printed through Python's sys.stdout)
    assert re.fullmatch(rf"rendered 1 image in \d+\.\d s: {re.escape(str(out))}\n", quiet.stdout)
    folder = next((tmp_path / "cache").glob("cube-*"))
    assert quiet.stderr.splitlines() == [
        f"converting cube.mha into the cache {folder} (once per file)",
        f"[1/1] rendering {out} (32x32, draft)",
        f"saving {blend}",
    ]
    loud = subprocess.run([*cmd, "--verbose"], capture_output=True, text=True, timeout=300, env=env)
    assert loud.returncode == 0, loud.stderr
    assert "Saved: '" in loud.stdout + loud.stderr
    assert f"[1/1] rendering {out} (32x32, draft)" in loud.stderr.splitlines()


@pytest.mark.render
def test_the_command_writes_jpeg_and_exr(tmp_path, capsys, cube_field):
    """The command refused everything but .png; render_still wrote PNG data named .jpg."""
    cube, red = cube_field
    for name, magic in (("x.jpg", b"\xff\xd8\xff"), ("x.exr", b"\x76\x2f\x31\x01")):
        out = tmp_path / name
        code, _, err = run(
            capsys, "render", str(cube), "--colors", str(red), "-o", str(out), "--size", "32",
            "32", "--preset", "final", *CUBE_CAMERA,
        )  # fmt: skip
        assert code == 0, err
        assert out.read_bytes()[: len(magic)] == magic


@pytest.mark.render
def test_render_operator_keeps_the_users_world_and_samples(addon, tmp_path, sample_labels,
                                                           sample_colors):  # fmt: skip
    """render_still unlinked a Sky Texture from the Background (strength 3 -> 1) and reset
    64 samples to the preset's; the preset now applies to a new scene or when it changes."""
    bpy = addon
    result = bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    )
    assert result == {"FINISHED"}
    scene = bpy.context.scene
    scene.label_volumes.render_size = (32, 32)
    scene.label_volumes.render_preset = "draft"
    assert bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "a.png")) == {"FINISHED"}
    assert scene.cycles.samples == 1 and scene.cycles.volume_step_rate == 4.0  # a new scene
    _, bg, sky = sky_world(bpy, scene)
    scene.cycles.samples = 64
    assert bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "b.png")) == {"FINISHED"}
    assert scene.cycles.samples == 64
    assert bg.inputs["Color"].links[0].from_node == sky
    assert bg.inputs["Strength"].default_value == 3.0
    # the sky shows: a blue sky (measured corners 69..159 red, 108..202 blue) in the corners
    # where a.png had the white background
    corners = read_png(tmp_path / "b.png")[[0, 0, -1, -1], [0, -1, 0, -1]].astype(int)
    assert (read_png(tmp_path / "a.png")[[0, 0, -1, -1], [0, -1, 0, -1]] >= 254).all()
    assert (corners[:, 2] > corners[:, 0] + 20).all() and corners.max() < 230, corners
    scene.label_volumes.render_preset = "final"  # asked for: another preset
    assert bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "c.png")) == {"FINISHED"}
    assert scene.cycles.samples == 1 and scene.cycles.volume_step_rate == 2.0
    scene.cycles.samples = 64  # asked for: the panel's "Apply Preset and Render"
    result = bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "d.png"), apply_preset=True)
    assert result == {"FINISHED"} and scene.cycles.samples == 1


def test_the_ui_does_not_import_the_command_line_and_cli_does_not_hide_import_errors():
    """scene_build imported render_cli (and render_cli scene_build): the UI loaded argparse's
    module; cli.py swallowed an ImportError of the render command."""
    ui = (
        "import sys, label_volumes.addon.scene.build, label_volumes.addon.ui.operators; "
        "print('label_volumes.addon.render.cli' in sys.modules)"
    )
    # the answer is the last line: Blender 5.2 may print "Using OCIO=..." first (its env)
    proc = subprocess.run([sys.executable, "-c", ui], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip().splitlines()[-1] == "False", proc.stderr
    plain = (
        "import sys, label_volumes.addon.plan.jobs; print('bpy' in sys.modules)"  # bpy-free jobs
    )
    proc = subprocess.run([sys.executable, "-c", plain], capture_output=True, text=True, timeout=99)
    assert proc.returncode == 0 and proc.stdout.strip().splitlines()[-1] == "False", proc.stderr
    broken = (
        "import sys; sys.modules['label_volumes.addon.render.cli'] = None; "
        "from label_volumes import cli; cli.main(['render', '--help'])"
    )
    proc = subprocess.run(
        [sys.executable, "-c", broken], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1
    assert "ModuleNotFoundError: import of label_volumes.addon.render.cli halted" in proc.stderr

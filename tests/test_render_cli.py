"""`label-volumes render` end to end: arguments, scene files, and pixels of real renders."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.plan.jobs import parse_structure_spec
from label_volumes.addon.render.cli import add_render_parser, jobs_from_args
from label_volumes.convert.errors import ArgumentError

from helpers import COLORS, SAMPLE, SAMPLE_LABELS, read_png, run, sample_scene, srgb8


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_render_parser(parser.add_subparsers())
    return parser.parse_args(["render", *argv])


#: A camera 200 mm in front of the cube's centre, looking straight through it.
CUBE_CAMERA = (
    "--camera-position", "10", "20", "-170", "--camera-focal-point", "10", "20", "30",
    "--camera-view-up", "0", "1", "0", "--camera-view-angle", "20",
)  # fmt: skip


@pytest.fixture
def cube_field(tmp_path):
    """A 40 mm cube of label 7 at 1 mm spacing, centred at (10, 20, 30) mm, and a red table."""
    return make_cube(tmp_path)


def make_cube(tmp_path):
    """The files of :func:`cube_field` in ``tmp_path``: (cube.mha, red.txt)."""
    import SimpleITK as sitk

    a = np.zeros((60, 60, 60), np.int16)
    a[10:50, 10:50, 10:50] = 7
    img = sitk.GetImageFromArray(a)
    img.SetOrigin((10 - 29.5, 20 - 29.5, 30 - 29.5))
    path = tmp_path / "cube.mha"  # MetaImage keeps the coordinates as written
    sitk.WriteImage(img, str(path))
    table = tmp_path / "red.txt"
    table.write_text("7,cube,255,0,0\n")
    return path, table


def test_structure_specs():
    s = parse_structure_spec("left_*=0.05,not-clipped,#ff8000")
    assert (s.selector, s.alpha, s.clipped, s.color) == (
        "left_*",
        0.05,
        False,
        (1.0, 128 / 255, 0.0),
    )
    assert parse_structure_spec("17=hidden").visible is False
    bad = {
        "17": "expected SELECTOR=SPEC",
        "=0.1": "expected SELECTOR=SPEC",
        "x=2": "opacity must be in 0..1",
        "x=bogus": "'bogus' is not an opacity, hidden, visible, #rrggbb, clipped, not-clipped, "
        "volume, surface\\[:A\\] or both\\[:A\\]",
        "x=#12": "'#12' is not an opacity",
        "x=#12345g": "bad colour '#12345g'",
    }
    for text, message in bad.items():
        with pytest.raises(ArgumentError, match=f"^--structure '{text}': {message}"):
            parse_structure_spec(text)


def test_scene_file_with_several_renders(tmp_path):
    scene = tmp_path / "views.toml"
    scene.write_text(
        sample_scene(64, 48)
        + """
structure = { "left_*" = "0.05", "300" = "hidden" }
[[render]]
output = "front.png"
view = "anterior"
[[render]]
output = "turn.png"
turntable = 3
clip_plane = [0, 0, 40, 0, 0, -1]
"""
    )
    jobs = jobs_from_args(parse("--scene", str(scene)))
    assert [j.output for j in jobs] == [tmp_path / "front.png", tmp_path / "turn.png"]
    assert jobs[0].size == (64, 48) and jobs[0].view == "anterior"
    assert [s.selector for s in jobs[1].structures] == ["left_*", "300"]
    assert jobs[1].clip_planes == [(0, 0, 40, 0, 0, -1)] and jobs[1].turntable == 3
    scene.write_text(scene.read_text() + "\nbogus = 1\n")
    with pytest.raises(ArgumentError, match=r"views.toml \[\[render\]\] 2: unknown key 'bogus'$"):
        jobs_from_args(parse("--scene", str(scene)))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--opacity", "2"], "command line: --opacity must be in 0..1, got 2.0"),
        (["--size", "0", "10"], "command line: size must be two whole numbers 1..16384"),
        (["--structure", "nothing*=0.1"], "--structure 'nothing*' matches no structure"),
        (["--structure", "x=loud"], "--structure 'x=loud': 'loud' is not an opacity, hidden, "
         "visible, #rrggbb, clipped, not-clipped, volume, surface[:A] or both[:A]"),
        (["--clip-box", "1", "0", "0", "1", "0", "1"],
         "command line: --clip-box needs XMIN < XMAX, YMIN < YMAX, ..."),
        (["--camera-view-angle", "200"],
         "command line: --camera-view-angle must be in (0, 180) degrees"),
        (["--background", "2", "0", "0"], "command line: --background takes display values 0..1"),
        # options that were silently ignored
        (["--clip-box-invert"], "command line: --clip-box-invert needs a --clip-box to invert"),
        (["--camera-view-up", "0", "0", "1"], "command line: --camera-view-up needs "
         "--camera-position (without a position the framing camera chooses its own view up)"),
        (["--view", "left", "--camera-focal-point", "0", "0", "0"],
         "command line: --view left and --camera-focal-point exclude each other"),
        # cameras that cannot be placed (were: exit 1 with a traceback)
        (["--camera-position", "1", "2", "3", "--camera-focal-point", "1", "2", "3"],
         "command line: the camera position (1, 2, 3) is the focal point: the camera has no "
         "direction to look in"),
        (["--camera-position", "0", "0", "9", "--camera-focal-point", "0", "0", "1",
          "--camera-view-up", "0", "0", "2"],
         "command line: the camera view up (0, 0, 2) is parallel to the view direction "
         "(0, 0, -1): choose a view up across it"),
        # outputs that cannot be written: refused before rendering
        (["--save-blend", "/proc/x.blend"], "command line: cannot write the scene "
         "/proc/x.blend: folder /proc is not writable"),
        (["--save-blend", "{tmp}/x.txt"], "command line: --save-blend {tmp}/x.txt: the file "
         "must end in .blend"),
        (["-o", "{tmp}/garbage.mha/x.png"], "command line: cannot write the image "
         "{tmp}/garbage.mha/x.png: {tmp}/garbage.mha is a file, not a folder"),
        (["-o", "{tmp}"], "command line: {tmp} is a folder: name the image file, e.g. "
         "{tmp}/x.png"),
        (["--camera-position", "1", "2", "nan"], "command line: --camera-position needs 3 "
         "finite numbers, got [1.0, 2.0, nan]"),
        (["-o", "{tmp}/x.bmp"], "command line: cannot write the image {tmp}/x.bmp: extension "
         "'.bmp'; use one of .png, .jpg, .jpeg, .exr, .tif, .tiff"),
        (["-o", "{tmp}/x.jpg", "--transparent"], "command line: x.jpg: JPEG has no alpha "
         "channel for --transparent; use .png, .exr or .tif"),
        (["-o", "{tmp}/t{x}_{frame}.png", "--turntable", "2"], "command line: turntable output "
         "'t{x}_{frame}.png': only {frame} (or e.g. {frame:03d}) may stand in braces; write "
         "{{ and }} for literal braces ('x')"),
    ],
)  # fmt: skip
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, message):
    (tmp_path / "garbage.mha").write_text("not an image")
    out = tmp_path / "x.png"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, _, err = run(capsys, "render", SAMPLE, "-o", str(out), "--size", "32", "32", *args)
    assert code == 2, err
    assert err.strip().splitlines()[-1] == "label-volumes: error: " + message.replace(
        "{tmp}", str(tmp_path)
    )
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.mha"]


def test_colors_with_a_converted_folder_exit_2(tmp_path, capsys):
    """--colors was ignored where SOURCE is a converted folder."""
    from label_volumes.convert.pipeline import convert

    atlas = tmp_path / "atlas"
    convert(SAMPLE, atlas)
    out = str(tmp_path / "x.png")
    code, _, err = run(capsys, "render", str(atlas), "--colors", COLORS, "-o", out)
    assert code == 2
    assert err.strip().splitlines() == [
        f"label-volumes: error: command line: --colors applies to a label field; {atlas} "
        "is a converted folder, whose colours were fixed when it was converted"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["atlas"]


def test_colors_with_a_brainglobe_folder_are_accepted(tmp_path):
    """A BrainGlobe (or OME-Zarr) folder is a label field: a table may rename and recolour."""
    from label_volumes.addon.plan.checks import check_job

    from zarr_fixtures import write_brainglobe_classic

    folder = write_brainglobe_classic(tmp_path / "bg")
    (job,) = jobs_from_args(parse(str(folder), "--colors", COLORS, "-o", str(tmp_path / "x.png")))
    check_job(job, "command line")  # no ArgumentError: the table is used when converting
    assert job.colors == Path(COLORS)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('transparent = "no"', "transparent must be true or false, got 'no'"),
        ("turntable = 2.7", "turntable must be a whole number, got 2.7"),
        ('view = "front"', "view must be one of anterior, posterior, left, right, superior, "
         "inferior, got 'front'"),
        ("size = [32.5, 32]", "size must be two whole numbers, got [32.5, 32]"),
        ('opacity = "0.1"', "opacity must be a number, got '0.1'"),
        ("camera_position = [1, 2]", "camera_position needs 3 finite numbers, got [1, 2]"),
    ],
)  # fmt: skip
def test_scene_file_values_of_the_wrong_kind_exit_2(tmp_path, capsys, line, message):
    """transparent = "no" gave RGBA, turntable = 2.7 two frames, view = "front" a traceback."""
    scene = tmp_path / "s.toml"
    scene.write_text(f'source = "{SAMPLE}"\n[[render]]\noutput = "x.png"\n{line}\n')
    code, _, err = run(capsys, "render", "--scene", str(scene))
    assert code == 2
    assert err.strip().splitlines() == [f"label-volumes: error: {scene} [[render]] 1: {message}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_scene_file_paths_relative_to_it_command_line_paths_to_the_cwd(tmp_path, monkeypatch):
    """-o and --save-blend on the command line were taken relative to the TOML's folder."""
    scenes, work = tmp_path / "scenes", tmp_path / "work"
    scenes.mkdir()
    work.mkdir()
    (scenes / "atlas.mha").write_bytes(SAMPLE_LABELS.read_bytes())
    scene = scenes / "one.toml"
    scene.write_text('source = "atlas.mha"\nsave_blend = "in_toml.blend"\n[[render]]\n')
    monkeypatch.chdir(work)
    (job,) = jobs_from_args(parse("--scene", "../scenes/one.toml", "-o", "out/x.png"))
    assert job.source == scenes / "atlas.mha" and job.save_blend == scenes / "in_toml.blend"
    assert job.output == work / "out" / "x.png"


@pytest.mark.parametrize(
    ("toml", "args", "message"),
    [
        ('[[render]]\nview = "left"\n[[render]]\nview = "right"\n', ["-o", "x.png"],
         "-o/--output names one file, but {scene} has 2 [[render]] tables: write output in "
         "each table instead"),
        ('output = "x.png"\n[[render]]\n[[render]]\nsave_blend = "b.blend"\n', [],
         "{tmp}/x.png would be written twice (jobs 1 and 2): give each its own file"),
        ('[[render]]\noutput = "t.png"\nturntable = 2\n[[render]]\noutput = "t_001.png"\n', [],
         "{tmp}/t_001.png would be written twice (jobs 1 and 2): give each its own file"),
        ('[[render]]\noutput = "a.png"\nsave_blend = "s.blend"\n[[render]]\n'
         'output = "b.png"\nsave_blend = "s.blend"\n', [],
         "{tmp}/s.blend would be written twice (jobs 1 and 2): give each its own file"),
    ],
)  # fmt: skip
def test_no_file_is_written_twice_by_a_batch(tmp_path, capsys, toml, args, message):
    """-o with a multi-image TOML used to overwrite one file with every image."""
    scene = tmp_path / "s.toml"
    scene.write_text(f'source = "{SAMPLE}"\nsize = [32, 32]\n{toml}')
    code, _, err = run(capsys, "render", "--scene", str(scene), *args)
    assert code == 2
    want = message.replace("{scene}", str(scene)).replace("{tmp}", str(tmp_path))
    assert err.strip().splitlines() == [f"label-volumes: error: {want}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_missing_source_exits_1(tmp_path, capsys):
    code, _, err = run(capsys, "render", str(tmp_path / "none.mha"), "-o", str(tmp_path / "x.png"))
    assert code == 1
    assert err.strip().splitlines() == [
        f"label-volumes: error: source not found: {tmp_path / 'none.mha'}"
    ]


def _render_cube(capsys, path: Path, table: Path, size: int, *options: str) -> np.ndarray:
    """The cube rendered by the command with CUBE_CAMERA at size x size: its pixels (RGB)."""
    out = path.parent / "cube.png"
    code, _, err = run(
        capsys, "render", str(path), "--colors", str(table), "-o", str(out),
        "--size", str(size), str(size), *options, *CUBE_CAMERA,
    )  # fmt: skip
    assert code == 0, err
    return read_png(out)[..., :3]


def test_opacity_through_a_40mm_cube_matches_the_transfer_function(capsys, cube_field):
    """Acceptance 1: alpha 0.05 per 1 mm, red, emission, white: centre G = B = sRGB(0.95^40)."""
    image = _render_cube(capsys, *cube_field, 64, "--preset", "final", "--opacity", "0.05",
                         "--background", "1", "1", "1")  # fmt: skip
    px = image[30:34, 30:34].reshape(-1, 3).mean(0)
    want = srgb8(0.95**40)
    assert px[0] == pytest.approx(255, abs=4)
    assert px[1] == pytest.approx(want, abs=4) and px[2] == pytest.approx(want, abs=4)
    assert np.all(image[0, 0] >= 254)  # white background


def test_display_compositing_blends_like_vtk(capsys, cube_field):
    """--compositing display blends the 0..255 numbers as VTK 5 did: G = B = 255 * 0.95^40."""
    image = _render_cube(capsys, *cube_field, 64, "--opacity", "0.05", "--compositing",
                         "display", "--background", "1", "1", "0.5")  # fmt: skip
    px = image[30:34, 30:34].reshape(-1, 3).mean(0)
    t = 0.95**40
    assert px == pytest.approx((255, 255 * t, 0.5 * 255 * t), abs=4)
    assert image[0, 0] == pytest.approx((255, 255, 128), abs=1)  # background as given


def test_opaque_structure_shows_its_table_colour(capsys, cube_field):
    """Acceptance 2 through the command: alpha 1 on black gives the table colour."""
    path, _ = cube_field
    table = path.parent / "teal.txt"
    table.write_text("7,cube,40,160,200\n")
    image = _render_cube(capsys, path, table, 48, "--preset", "draft", "--opacity", "1",
                         "--background", "0", "0", "0")  # fmt: skip
    px = image[22:26, 22:26].reshape(-1, 3).mean(0)
    assert px == pytest.approx((40, 160, 200), abs=4)


def test_sample_renders_hidden_transparent_and_scene_files(tmp_path):
    """One process: the sample, every structure hidden, transparent film, a turntable."""
    scene = tmp_path / "scene.toml"
    scene.write_text(
        sample_scene(48, 48)
        + """
[[render]]
output = "plain.png"
[[render]]
output = "hidden.png"
structure = { "*" = "hidden" }
[[render]]
output = "transparent.png"
transparent = true
[[render]]
output = "turn_{frame}.png"
turntable = 2
save_blend = "scene.blend"
"""
    )
    proc = subprocess.run(
        [sys.executable, "-m", "label_volumes", "render", "--scene", str(scene)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "[5/5] rendering" in proc.stderr
    plain = read_png(tmp_path / "plain.png")
    assert plain.shape == (48, 48, 3)
    coloured = (np.abs(plain.astype(int) - 255).sum(-1) > 30).mean()
    assert 0.1 < coloured < 0.9  # the atlas is framed: there and not filling the picture
    assert np.all(read_png(tmp_path / "hidden.png") >= 254)
    rgba = read_png(tmp_path / "transparent.png")
    assert rgba.shape[-1] == 4 and rgba[0, 0, 3] == 0 and rgba[..., 3].max() > 200
    a, b = read_png(tmp_path / "turn_0.png"), read_png(tmp_path / "turn_1.png")
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 2  # the view turned
    assert (tmp_path / "scene.blend").stat().st_size > 10_000


def test_denoised_renders_keep_geometry_and_clean_corners(tmp_path, capsys, cube_field):
    """final (denoised) is rendered with an overscan border that is cut off: the cube lands on
    the same pixels as in draft, and no corner pixel is tinted (OIDN corrupts corners)."""
    path, table = cube_field
    masks = {}
    for preset in ("draft", "final"):
        out = tmp_path / f"{preset}.png"
        code, _, err = run(
            capsys, "render", str(path), "--colors", str(table), "-o", str(out),
            "--size", "72", "56", "--preset", preset, "--opacity", "0.5",
            "--background", "0.2", "0.4", "0.6", "--camera-position", "30", "20", "-170",
            "--camera-focal-point", "10", "20", "30", "--camera-view-up", "0", "1", "0",
        )  # fmt: skip
        assert code == 0, err
        image = read_png(out).astype(int)
        assert image.shape == (56, 72, 3)
        background = np.round(255 * np.array([0.2, 0.4, 0.6]))
        for corner in (image[0, 0], image[0, -1], image[-1, 0], image[-1, -1]):
            assert np.abs(corner - background).max() <= 2, (preset, corner)
        masks[preset] = np.abs(image - background).max(-1) > 60
    box = {
        p: (np.nonzero(m.any(1))[0][[0, -1]], np.nonzero(m.any(0))[0][[0, -1]])
        for p, m in masks.items()
    }
    assert masks["draft"].mean() > 0.1  # the cube is there
    assert np.abs(np.subtract(box["draft"], box["final"])).max() <= 1

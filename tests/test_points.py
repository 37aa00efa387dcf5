"""Points in the atlas (issue 20): point files read and checked, their colours and legend
entries, and spheres rendered where VTK's camera projects them, cut by the clip objects.

Renders are of the sample with every structure hidden, 64 px, ``draft``, on white, through a
known VTK camera; a sphere is found in the image by its colour's coverage of each pixel (the
share of the colour in a blend with the white background), its centre as the coverage-weighted
centroid.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from label_volumes.addon.plan.userdata.job import legend_entries
from label_volumes.addon.plan.userdata.palette import LegendEntry, palette8
from label_volumes.addon.plan.userdata.point_files import read_point_file
from label_volumes.addon.plan.userdata.points import default_point_radius, point_layer
from label_volumes.addon.plan.vtk_camera import VtkCamera, project_vtk
from label_volumes.addon.render.cli import jobs_from_args
from label_volumes.convert.errors import InputError

import helpers
from helpers import COLORS, SAMPLE, FakeLayout, read_png, run

addon = helpers.addon  # the fixtures, shared
loaded = helpers.loaded

SIZE = 64
CAMERA = VtkCamera((-90.0, -130.0, 95.0), (-13.0, 3.0, 49.0), (0.0, 0.0, 1.0), 30.0)
CAMERA_ARGS = (
    "--camera-position", *map(str, CAMERA.position),
    "--camera-focal-point", *map(str, CAMERA.focal_point),
    "--camera-view-up", *map(str, CAMERA.view_up),
    "--camera-view-angle", str(CAMERA.view_angle_deg),
)  # fmt: skip


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def render_points(capsys, out: Path, *options: str) -> np.ndarray:
    """The sample with every structure hidden and ``options`` (``--points`` ...), rendered
    at 64 px through CAMERA: its RGB as float levels, row 0 at the top."""
    code, _, err = run(
        capsys, "render", SAMPLE, "--colors", COLORS, "-o", str(out), "--size", str(SIZE),
        str(SIZE), "--preset", "draft", "--structure", "*=hidden", *CAMERA_ARGS, *options,
    )  # fmt: skip
    assert code == 0, err
    return read_png(out)[..., :3].astype(np.float64)


def coverage(image: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Per pixel, the share a of ``color`` in a blend a C + (1 - a) white that explains the
    pixel (0 where no such blend comes within 12 levels, and below a = 0.1: the background's
    noise)."""
    white = np.full(3, 255.0)
    towards = np.asarray(color, float) - white
    a = np.clip(((image - white) @ towards) / (towards @ towards), 0.0, 1.0)
    residual = np.linalg.norm(image - (white + a[..., None] * towards), axis=-1)
    return np.where((residual < 12.0) & (a > 0.1), a, 0.0)


def centroid(weight: np.ndarray) -> np.ndarray:
    """The weighted centroid (x right, y down; pixel i covers [i, i + 1))."""
    ys, xs = np.mgrid[0 : weight.shape[0], 0 : weight.shape[1]] + 0.5
    return np.array([(weight * xs).sum(), (weight * ys).sum()]) / weight.sum()


# --- reading and checking (no Blender) --------------------------------------------------------


def test_csv_groups_colours_radii_and_legend(tmp_path):
    path = write(tmp_path / "cells.csv", "# exported\nX, Y, Z,Group,colour,radius,extra\n"
                 "1,2,3,neurons,,0.5,a\n4,5,6,glia,#ff8000,,b\n7,8,9,neurons,,,c\n"
                 "\n10,11,12,,,,d\n")  # fmt: skip
    layer = point_layer([path])
    np.testing.assert_array_equal(layer.xyz, [[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]])
    assert layer.groups == ("neurons", "glia", "cells")  # an empty group: the file's name
    first, second, third = palette8(3)
    assert [tuple(c) for c in layer.color] == [first, (255, 128, 0), first, third]
    np.testing.assert_array_equal(layer.radii(2.0), [0.5, 2.0, 2.0, 2.0])
    assert layer.legend() == [
        LegendEntry("neurons", first), LegendEntry("glia", (255, 128, 0)),
        LegendEntry("cells", third),
    ]  # fmt: skip
    assert palette8(2) == [first, second]  # a stable prefix


def test_groups_share_colours_across_files_and_numpy_files_read_alike(tmp_path):
    xyz = np.arange(12.0).reshape(4, 3)
    np.save(tmp_path / "plain.npy", xyz)
    rows = np.zeros(2, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("group", "U8")])
    rows["group"] = ["a", "b"]
    np.save(tmp_path / "table.npy", rows)
    np.savez(tmp_path / "arrays.npz", xyz=xyz[:2], group=np.array([2, 2]), radius=[1.0, 2.0],
             color=np.array([[1, 2, 3], [4, 5, 6]]))  # fmt: skip
    write(tmp_path / "more.csv", "x\ty\tz\tgroup\n0\t0\t0\tb\n")
    plain = read_point_file(tmp_path / "plain.npy")
    np.testing.assert_array_equal(plain.xyz, xyz)
    assert plain.group_names == ("plain",)
    arrays = read_point_file(tmp_path / "arrays.npz")
    assert arrays.group_names == ("2",) and arrays.radius.tolist() == [1.0, 2.0]
    assert arrays.colors.tolist() == [[1, 2, 3], [4, 5, 6]]
    layer = point_layer([tmp_path / "table.npy", tmp_path / "more.csv"])
    assert layer.groups == ("a", "b")
    assert tuple(layer.color[1]) == tuple(layer.color[2]) == palette8(2)[1]  # b in both files


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("none.csv", None, "points file not found: {path}"),
        (
            "cells.csv",
            "a,b,c\n1,2,3\n",
            r"cells.csv: no x, y, z columns \(points need x, y, z "
            r"in mm; found: a, b, c\)",
        ),
        ("cells.csv", "x,y\n1,2\n", "cells.csv: no z column"),
        ("cells.csv", "x,y,z\n1,2,3\n4,five,6\n", "cells.csv line 3: y 'five' is not a number"),
        ("cells.csv", "x,y,z\n1,2,nan\n", "cells.csv line 2: z nan is not finite"),
        ("cells.csv", "x,y,z\n1,2\n", "cells.csv line 2: 2 values, the header names 3"),
        (
            "cells.csv",
            "x,y,z,color\n1,2,3,red\n",
            "cells.csv line 2: colour 'red' is not #rrggbb",
        ),
        ("cells.csv", "x,y,z,radius\n1,2,3,-1\n", "cells.csv line 2: radius must be > 0 mm"),
        ("cells.csv", "x,y,z\n", "cells.csv: no points"),
        ("cells.csv", "", "cells.csv: empty"),
        ("cells.txt", "x,y,z\n1,2,3\n", r"cells.txt: points must be a .csv, .npy or .npz file"),
        ("cells.npy", "not numpy", "cells.npy: not a NumPy .npy file"),
    ],
)
def test_bad_point_files_are_one_line(tmp_path, name, text, message):
    path = tmp_path / name
    if text is not None:
        write(path, text)
    with pytest.raises(InputError, match="^" + message.format(path=path)) as caught:
        point_layer([path])
    assert "\n" not in str(caught.value)


def test_bad_point_files_exit_1_with_one_line_before_converting(tmp_path, capsys):
    bad = write(tmp_path / "cells.csv", "x,y,z\n1,2,oops\n")
    code, _, err = run(capsys, "render", SAMPLE, "--colors", COLORS, "-o",
                       str(tmp_path / "x.png"), "--points", str(bad))  # fmt: skip
    assert code == 1
    assert err.strip().splitlines() == [
        "label-volumes: error: cells.csv line 2: z 'oops' is not a number"
    ]
    code, _, err = run(capsys, "render", SAMPLE, "-o", str(tmp_path / "x.png"),
                       "--points", str(tmp_path / "gone.csv"))  # fmt: skip
    assert (code, err.strip()) == (
        1, f"label-volumes: error: points file not found: {tmp_path / 'gone.csv'}"
    )  # fmt: skip
    code, _, err = run(capsys, "render", SAMPLE, "-o", str(tmp_path / "x.png"),
                       "--point-radius", "1")  # fmt: skip
    assert code == 2 and "--point-radius needs --points FILE" in err


def test_toml_points_are_relative_to_the_scene_file(tmp_path, monkeypatch, capsys):
    import argparse

    from label_volumes.addon.render.cli import add_render_parser

    write(tmp_path / "cells.csv", "x,y,z,group\n0,0,0,a\n1,1,1,b\n")
    scene = write(tmp_path / "scene.toml", f'source = "{SAMPLE}"\npoints = ["cells.csv"]\n'
                  'point_radius = 0.5\n[[render]]\noutput = "a.png"\n')  # fmt: skip
    parser = argparse.ArgumentParser()
    add_render_parser(parser.add_subparsers())
    monkeypatch.chdir(tmp_path.parent)
    (job,) = jobs_from_args(parser.parse_args(["render", "--scene", str(scene)]))
    assert job.points == [tmp_path / "cells.csv"] and job.point_radius == 0.5
    assert [e.name for e in legend_entries(job)] == ["a", "b"]
    write(scene, f'source = "{SAMPLE}"\npoints = "cells.csv"\npoint_radius = -1\n'
          'output = "a.png"\n')  # fmt: skip
    code, _, err = run(capsys, "render", "--scene", str(scene))
    assert code == 2 and "--point-radius must be > 0 mm" in err


def test_default_radius_is_a_fraction_of_the_atlas_diagonal():
    assert default_point_radius((0, 0, 0), (300, 0, 400)) == pytest.approx(500 / 400)


# --- renders ----------------------------------------------------------------------------------

POINTS = np.array([[-13.0, 3.0, 49.0], [-30.0, -5.0, 60.0], [0.0, 15.0, 35.0]])


@pytest.mark.render
def test_sphere_centres_land_within_a_pixel_of_vtk_projection(blender, tmp_path, capsys):
    rows = "".join(f"{x},{y},{z},g{n}\n" for n, (x, y, z) in enumerate(POINTS))
    cells = write(tmp_path / "cells.csv", "x,y,z,group\n" + rows)
    image = render_points(capsys, tmp_path / "p.png", "--points", str(cells),
                          "--point-radius", "3")  # fmt: skip
    expected = project_vtk(POINTS, CAMERA, SIZE, SIZE)
    entries = legend_entries(_job(cells))
    assert [e.name for e in entries] == ["g0", "g1", "g2"]
    for entry, where in zip(entries, expected, strict=True):
        weight = coverage(image, entry.color)
        assert weight.sum() > 6.0, entry  # a sphere of about 3 px across
        assert np.linalg.norm(centroid(weight) - where) < 1.0, (entry, centroid(weight), where)
        y, x = np.unravel_index(np.argmax(weight), weight.shape)
        assert np.abs(image[y, x] - entry.color).max() <= 2  # drawn in its legend colour


def _job(cells: Path):
    from label_volumes.addon.plan.jobs import RenderJob

    return RenderJob(source=Path(SAMPLE), output=Path("x.png"), points=[cells])


@pytest.mark.render
def test_a_point_outside_a_clip_plane_is_not_drawn(blender, tmp_path, capsys):
    cells = write(tmp_path / "cells.csv", "x,y,z,color\n-30,3,49,#ff0000\n0,3,49,#0000ff\n")
    keep_right = ("--clip-plane", "-15", "0", "0", "1", "0", "0")  # keeps x >= -15 mm
    image = render_points(capsys, tmp_path / "c.png", "--points", str(cells),
                          "--point-radius", "3", *keep_right)  # fmt: skip
    assert coverage(image, (255, 0, 0)).sum() == 0.0
    blue = coverage(image, (0, 0, 255))
    assert blue.sum() > 6.0
    assert np.linalg.norm(centroid(blue) - project_vtk([0, 3, 49], CAMERA, SIZE, SIZE)) < 1.0


# --- the panel --------------------------------------------------------------------------------


def test_load_points_operator_adds_files_and_reports_bad_ones(loaded, tmp_path):
    import bpy

    from label_volumes.addon.scene.userdata.points import RADIUS_ATTR, point_files, points_object

    a = write(tmp_path / "a.csv", "x,y,z\n0,0,40\n1,1,41\n")
    b = write(tmp_path / "b.csv", "x,y,z,radius\n2,2,42,1.5\n")
    assert bpy.ops.label_volumes.load_points(filepath=str(a)) == {"FINISHED"}
    assert bpy.ops.label_volumes.load_points(filepath=str(b), radius=0.5) == {"FINISHED"}
    obj = points_object(loaded)
    assert point_files(loaded) == [a, b] and obj.parent == loaded
    assert len(obj.data.vertices) == 3 and obj.modifiers[0].node_group is not None
    radius = [v.value for v in obj.data.attributes[RADIUS_ATTR].data]
    assert radius == pytest.approx([0.5, 0.5, 1.5])
    with pytest.raises(RuntimeError, match=r"bad\.csv: no x, y, z columns"):
        bpy.ops.label_volumes.load_points(filepath=str(write(tmp_path / "bad.csv", "q\n1\n")))
    assert point_files(loaded) == [a, b]  # unchanged
    calls = []  # the Look panel shows the button
    bpy.types.VIEW3D_PT_label_volumes_look.draw(
        SimpleNamespace(layout=FakeLayout(calls)), bpy.context
    )
    assert ("operator", "label_volumes.load_points") in calls
    assert bpy.ops.label_volumes.remove_atlas() == {"FINISHED"}
    assert not bpy.data.meshes and not bpy.data.node_groups and not bpy.data.materials

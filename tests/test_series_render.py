"""Rendering a label field over time (addon/plan/series.py, the atlas's volume sequences): a
frame per time point by default, ``--time T``, ``frames_per_time_point`` and ``time_path``; the
moving cube's silhouette centre where VTK's camera model puts it, a label gone at time point 3
gone from frame 3."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

from fields import moving_cube
from helpers import read_png, run

pytestmark = pytest.mark.render

T = 5
SHAPE = (16, 12, 10)
AFFINE = np.diag([1.0, 1.0, 1.0, 1.0])
CAMERA = ["--camera-position", "8", "6", "60", "--camera-focal-point", "8", "6", "4",
          "--camera-view-up", "0", "1", "0", "--orthographic", "--parallel-scale", "8"]  # fmt: skip
COMMON = ["--size", "64", "64", "--preset", "draft", "--opacity", "0.9", "--unit-distance",
          "0.5", *CAMERA]  # fmt: skip


def _write_source(folder: Path, labels: np.ndarray, kind: str) -> Path:
    """The series as a 4D NIfTI, an OME-Zarr image with a t axis, or numbered 3D files (a
    quoted pattern), every kind with voxel (i, j, k) at world (i, j, k) mm, 2 s apart."""
    if kind == "nifti4d":
        img = nib.Nifti1Image(labels, AFFINE)
        img.header.set_xyzt_units("mm", "sec")
        img.header["pixdim"][4] = 2.0
        nib.save(img, str(folder / "cells.nii.gz"))
        return folder / "cells.nii.gz"
    if kind == "files":
        for t in range(labels.shape[3]):
            nib.save(nib.Nifti1Image(labels[..., t], AFFINE), str(folder / f"seg_t{t}.nii.gz"))
        return folder / "seg_t*.nii.gz"
    from zarr_fixtures import multiscales, write_ome_zarr2

    axes = [{"name": "t", "type": "time", "unit": "second"},
            *({"name": a, "type": "space", "unit": "millimeter"} for a in "zyx")]  # fmt: skip
    ms = multiscales(axes, [[2.0, 1.0, 1.0, 1.0]], [[0.0, 0.0, 0.0, 0.0]])
    data = np.ascontiguousarray(labels.transpose(3, 2, 1, 0))  # t, z, y, x
    return write_ome_zarr2(folder / "cells.ome.zarr", [data], ms, chunks=(1, 4, 4, 4))


@pytest.fixture(scope="module", params=["nifti4d", "omezarr", "files"])
def series(request, tmp_path_factory) -> Path:
    """A converted series from each kind of input (:func:`_converted`)."""
    return _converted(tmp_path_factory.mktemp(f"series_{request.param}"), request.param)


def _converted(folder: Path, kind: str) -> Path:
    """A converted series: label 1 a 3-voxel cube moving +1 voxel in i and j per time point,
    label 2 a voxel block present at time points 0-2 only."""
    labels = moving_cube(SHAPE, T)
    labels[12:15, 1:3, 2:5, :3] = 2
    src = _write_source(folder, labels, kind)
    table = folder / "t.txt"
    table.write_text("1,cube,230,60,40\n2,block,40,80,230\n")
    out = folder / "atlas"
    proc = subprocess.run([sys.executable, "-m", "label_volumes", "convert", str(src), "--colors",
                           str(table), "-o", str(out)], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def _cube_centre_px(t: int) -> tuple[float, float]:
    """Where VTK's camera model (orthographic, from +z, view up +y) puts the cube's centre."""
    from label_volumes.addon.plan.vtk_camera import VtkCamera, project_vtk

    centre = np.array([2 + t + 1, 3 + t + 1, 4 + 1], float)  # voxel centres = world mm here
    cam = VtkCamera((8, 6, 60), (8, 6, 4), (0, 1, 0), 30.0, parallel_scale=8.0)
    return tuple(project_vtk(centre, cam, 64, 64))  # type: ignore[return-value]


def _masks(png: Path) -> tuple[np.ndarray, np.ndarray]:
    rgb = read_png(png)[..., :3].astype(int)
    red = (rgb[..., 0] > rgb[..., 2] + 40) & (rgb.max(-1) < 250)
    blue = (rgb[..., 2] > rgb[..., 0] + 40) & (rgb.max(-1) < 250)
    return red, blue


def test_a_series_renders_a_frame_per_time_point(series, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "f_{frame}.png"
    code, stdout, err = run(capsys, "render", str(series), "-o", str(out), *COMMON)
    assert code == 0, err
    assert stdout.startswith(f"rendered {T} images")
    for t in range(T):
        red, blue = _masks(tmp_path / f"f_{t}.png")
        assert red.sum() > 10, t
        ys, xs = np.nonzero(red)
        x, y = _cube_centre_px(t)
        assert abs(xs.mean() + 0.5 - x) <= 1.0 and abs(ys.mean() + 0.5 - y) <= 1.0, (t, x, y)
        assert (blue.sum() > 5) == (t < 3), t  # the block is gone from time point 3


def test_time_picks_one_and_time_path_maps_frames(series, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    one = tmp_path / "t3.png"
    code, stdout, err = run(capsys, "render", str(series), "-o", str(one), *COMMON, "--time", "3")
    assert code == 0 and stdout.startswith("rendered 1 image"), err
    _, xs = np.nonzero(_masks(one)[0])
    assert abs(xs.mean() + 0.5 - _cube_centre_px(3)[0]) <= 1.0
    toml = tmp_path / "turn.toml"
    toml.write_text(
        f'source = "{series}"\nsize = [48, 48]\npreset = "draft"\n[[render]]\n'
        f'output = "{tmp_path}/k_{{frame}}.png"\nframes = 7\n'
        "time_path = [{frame = 0, time = 0}, {frame = 6, time = 4}]\n"
        f'[[render]]\noutput = "{tmp_path}/p_{{frame}}.png"\nframes_per_time_point = 2\n'
    )
    code, stdout, err = run(capsys, "render", "--scene", str(toml))
    assert code == 0, err
    assert stdout.startswith(f"rendered {7 + 2 * T} images"), stdout
    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.plan.series import time_point_of

    job = RenderJob(source=series, output=tmp_path / "x.png", series_length=T,
                    frames_per_time_point=2)  # fmt: skip
    assert [time_point_of(job, f) for f in range(2 * T)] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    frames = [read_png(tmp_path / f"p_{f}.png") for f in range(2 * T)]
    assert np.array_equal(frames[2], frames[3]) and not np.array_equal(frames[3], frames[4])


def test_time_options_are_checked_against_the_series(series, tmp_path, capsys):
    from helpers import COLORS, SAMPLE

    out = tmp_path / "x.png"
    code, _, err = run(capsys, "render", str(series), "-o", str(out), "--time", "9")
    assert code == 2 and "time point 9 is not one of the series' 0..4" in err
    code, _, err = run(capsys, "render", str(series), "-o", str(out), "--size", "16", "16",
                       "--preset", "draft")  # fmt: skip
    assert code == 0, err  # a whole series writes numbered frames, as a turntable does
    assert len(list(tmp_path.glob("x_*.png"))) == T and not out.exists()
    code, _, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
                       "--time", "1")  # fmt: skip
    assert code == 2 and "--time needs a series" in err


def test_in_blender_the_scene_frame_is_the_time_point(series, blender):
    """A loaded series: each structure a volume sequence; at the scene's frame 1 + t Blender
    reads time point t's file (its own sequence mapping), and the combined volume the panel
    renders is built from the same files."""
    from label_volumes.addon.scene.atlas import load_atlas, show_time_point
    from label_volumes.addon.scene.combined.volume import _parts
    from label_volumes.addon.scene.objects import time_point

    bpy = blender
    scene = bpy.data.scenes[0]
    atlas = load_atlas(series, scene=scene)
    cube = atlas.structures[1]
    assert cube.data.is_sequence and cube.data.frame_duration == T
    for t in (0, 3):
        show_time_point(scene, atlas, t)
        assert scene.frame_current == 1 + t and time_point(scene, cube.data) == t
        evaluated = cube.evaluated_get(bpy.context.evaluated_depsgraph_get())
        assert Path(evaluated.data.grids.frame_filepath).name == f"1_cube_{t:04d}.vdb"
        (part,) = _parts([cube], display=False, scene=scene)
        assert part.file.name == f"1_cube_{t:04d}.vdb"


@pytest.mark.farm
def test_worker_processes_render_the_series_as_one_process_does(tmp_path):
    """``--workers 2``: the same frames, time point by time point, as the serial run."""
    (tmp_path / "in").mkdir()
    series = _converted(tmp_path / "in", "nifti4d")
    cmd = [sys.executable, "-m", "label_volumes", "render", str(series), *COMMON]
    for name, extra in (("serial", []), ("workers", ["--workers", "2"])):
        (tmp_path / name).mkdir()
        proc = subprocess.run([*cmd, "-o", str(tmp_path / name / "f_{frame}.png"), *extra],
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    for t in range(T):
        a, b = (read_png(tmp_path / n / f"f_{t}.png") for n in ("serial", "workers"))
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1, t


def test_the_panel_imports_a_4d_field_as_volume_sequences(tmp_path, blender, monkeypatch):
    """*Import Label Field* of a 4D NIfTI: converted into the cache as a series, loaded with
    every structure a volume sequence of its time points."""
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    src = _write_source(tmp_path, moving_cube(SHAPE, T), "nifti4d")
    label_volumes.register()
    try:
        bpy = blender
        assert bpy.ops.label_volumes.import_label_field(filepath=str(src)) == {"FINISHED"}
        root = bpy.context.scene.label_volumes.atlas
        volumes = [o.data for o in root.children if o.type == "VOLUME"]
        assert volumes and all(v.is_sequence and v.frame_duration == T for v in volumes)
    finally:
        label_volumes.unregister()

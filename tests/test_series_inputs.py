"""Label fields over time from the three kinds of input (a 4D NIfTI, an OME-Zarr image with a t
axis, a numbered series of 3D files): a cube moving one voxel along i and j per time point is,
in every time point's grid file, exactly where the input puts it in world mm, as the input's own
geometry (nibabel's affine, NGFF's scale and translation) says and OpenVDB reads the files back;
a label that vanishes at one time point keeps an empty grid file there; meshes per time point.
"""

from __future__ import annotations

import json
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

from label_volumes.convert.errors import InputError
from label_volumes.convert.manifest import check_grid_files, read_manifest
from label_volumes.convert.mesh.export import MeshOptions
from label_volumes.convert.mesh.files import read_mesh_file
from label_volumes.convert.pipeline import ConvertOptions, convert

from fields import moving_cube
from helpers import dense, read_grids, run
from zarr_fixtures import multiscales, write_ome_zarr2, write_ome_zarr3

T = 5
#: A mirrored, anisotropic, shifted NIfTI affine (the converter reverses index i for it).
AFFINE = np.array([[-0.5, 0, 0, 10.0], [0, 1.0, 0, -5.0], [0, 0, 2.0, 3.0], [0, 0, 0, 1]])


def active_world(path: Path) -> np.ndarray:
    """World positions (mm) of the active voxels of a VDB file's density grid, sorted, as
    OpenVDB's own transform puts them."""
    grid = next(g for g in read_grids(path) if g.name == "density")
    if grid.activeVoxelCount() == 0:
        return np.zeros((0, 3))
    values, lo = dense(grid)
    ijk = np.argwhere(values > 0) + np.asarray(lo)
    return _sorted([grid.transform.indexToWorld(tuple(int(v) for v in p)) for p in ijk])


def _sorted(points) -> np.ndarray:
    p = np.round(np.asarray(points, float).reshape(-1, 3), 6)
    return p[np.lexsort(p.T[::-1])]


def grid_file(out: Path, label: int, t: int) -> Path:
    return out / "structures" / f"{label}_label_{label}_{t:04d}.vdb"


def check_moving(out: Path, expected: list[np.ndarray], label: int = 1) -> None:
    """Every time point's grid holds exactly the expected voxel centres (world mm)."""
    for t, world in enumerate(expected):
        got = active_world(grid_file(out, label, t))
        assert got.shape == world.shape and np.allclose(got, _sorted(world), atol=1e-5), t


def write_nifti_4d(path: Path, labels: np.ndarray, step: float = 250.0, unit: str = "msec"):
    img = nib.Nifti1Image(labels, AFFINE)
    img.header.set_xyzt_units("mm", unit)
    img.header["pixdim"][4] = step
    nib.save(img, str(path))
    return path


def nifti_world(labels: np.ndarray, label: int = 1) -> list[np.ndarray]:
    """nibabel's world positions of the label's voxels at each time point."""
    return [
        nib.affines.apply_affine(AFFINE, np.argwhere(labels[..., t] == label))
        for t in range(labels.shape[3])
    ]


# -- 4D NIfTI ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["cube.nii.gz", "cube.nii"])
def test_4d_nifti_puts_the_cube_where_nibabel_does_at_every_time_point(tmp_path, name):
    labels = moving_cube(count=T)
    source = write_nifti_4d(tmp_path / name, labels)
    said: list[str] = []
    result = convert(source, tmp_path / "out", ConvertOptions(smooth=0.0), info=said.append)
    check_moving(tmp_path / "out", nifti_world(labels))
    m = read_manifest(tmp_path / "out")
    assert m.time_points == [0.0, 0.25, 0.5, 0.75, 1.0] and m.time_unit == "s"
    assert said == [
        f"{name}: NIfTI 4D of 5 time points, 0.25 s apart (its own: pixdim[4] = 250 ms)"
    ]
    (s,) = m.structures
    assert s.time_points == list(range(T)) and s.file == "structures/1_label_1_0000.vdb"
    assert s.voxel_count == 27 and result.voxels == 27
    world = np.concatenate(nifti_world(labels))  # the box and shape of every time point
    assert np.allclose(s.bbox_world, [world.min(0), world.max(0)])
    assert m.reversed_axis == 0 and np.linalg.det(np.asarray(m.index_to_world)[:3, :3]) > 0
    assert "5 time points" in result.summary()


@pytest.mark.parametrize(
    ("unit", "pixdim", "step"), [("sec", 2.0, 2.0), ("msec", 40.0, 0.04), ("usec", 500.0, 5e-4)]
)
def test_4d_nifti_time_step_and_unit_make_the_time_points(tmp_path, unit, pixdim, step):
    source = write_nifti_4d(tmp_path / "t.nii.gz", moving_cube(count=3), pixdim, unit)
    convert(source, tmp_path / "out")
    data = json.loads((tmp_path / "out" / "atlas.json").read_text())
    assert data["time_points"] == pytest.approx([0.0, step, 2 * step]) and data["time_unit"] == "s"
    convert(source, tmp_path / "given", ConvertOptions(time_step=0.5))
    assert read_manifest(tmp_path / "given").time_points == [0.0, 0.5, 1.0]


def test_4d_nifti_without_a_time_unit_steps_1_s_and_says_so(tmp_path):
    source = write_nifti_4d(tmp_path / "t.nii.gz", moving_cube(count=2), 3.0, "unknown")
    said: list[str] = []
    convert(source, tmp_path / "out", info=said.append)
    assert read_manifest(tmp_path / "out").time_points == [0.0, 1.0]
    assert said == [
        "t.nii.gz: NIfTI 4D of 2 time points, 1 s apart (the default: xyzt_units gives no time "
        "unit; --time-step sets it)"
    ]


def test_a_5d_nifti_with_one_component_is_a_series(tmp_path):
    labels = moving_cube(count=3)
    nib.save(nib.Nifti1Image(labels[..., None], AFFINE), str(tmp_path / "five.nii"))
    assert nib.load(str(tmp_path / "five.nii")).header["dim"][0] == 5
    convert(tmp_path / "five.nii", tmp_path / "out", ConvertOptions(smooth=0.0))
    check_moving(tmp_path / "out", nifti_world(labels))


# -- OME-Zarr with a t axis ----------------------------------------------------------------------

SPACE = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
TIME = {"name": "t", "type": "time", "unit": "millisecond"}
SCALE0, SHIFT0 = [2.0, 1.0, 0.5], [100.0, 50.0, 10.0]  # z, y, x in um


def write_zarr_series(path: Path, labels: np.ndarray, kind: str, channel: bool) -> Path:
    """Two pyramid levels of a [i, j, k, t] field as tczyx (or tzyx), 250 ms apart."""
    data = labels.transpose(3, 2, 1, 0)  # t, z, y, x
    lead, chunks = ([TIME, {"name": "c", "type": "channel"}], (1, 1, 4, 4, 4)) if channel else (
        [TIME], (1, 4, 4, 4))  # fmt: skip
    if channel:
        data = data[:, None]
    level1 = data[..., ::2, ::2, ::2].copy()
    ones = [1.0] * (len(lead) - 1)
    scales = [[250.0, *ones, *SCALE0], [250.0, *ones, *(2 * s for s in SCALE0)]]
    shift1 = [t + s / 2 for t, s in zip(SHIFT0, SCALE0, strict=True)]
    shifts = [[0.0, *[0.0] * len(ones), *SHIFT0], [0.0, *[0.0] * len(ones), *shift1]]
    ms = multiscales([*lead, *SPACE], scales, shifts)
    write = write_ome_zarr2 if kind == "ngff04" else write_ome_zarr3
    return write(path, [np.ascontiguousarray(data), level1], ms, chunks=chunks)


def zarr_world(labels: np.ndarray, level: int) -> list[np.ndarray]:
    """World mm of the label's voxels at each time point: scale * index + translation (um)."""
    f = 2**level
    scale, shift = np.array(SCALE0) * f, np.array(SHIFT0) + np.array(SCALE0) * (f - 1) / 2
    worlds = []
    for t in range(labels.shape[3]):
        zyx = np.argwhere(labels[::f, ::f, ::f, t].transpose(2, 1, 0) == 1)
        worlds.append(((zyx * scale + shift)[:, ::-1]) / 1000.0)
    return worlds


@pytest.mark.parametrize("channel", [True, False], ids=["tczyx", "tzyx"])
@pytest.mark.parametrize("kind", ["ngff04", "ngff05"])
@pytest.mark.parametrize("level", [0, 1])
def test_omezarr_t_axis_puts_the_cube_where_ngff_does(tmp_path, kind, channel, level):
    labels = moving_cube((16, 12, 8), count=T, start=(2, 2, 2), size=4)
    source = write_zarr_series(tmp_path / "cells.ome.zarr", labels, kind, channel)
    said: list[str] = []
    options = ConvertOptions(smooth=0.0, level=level)
    convert(source, tmp_path / "out", options, info=said.append)
    check_moving(tmp_path / "out", zarr_world(labels, level))
    m = read_manifest(tmp_path / "out")
    assert m.time_points == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert said[0] == (
        "cells.ome.zarr: OME-Zarr of 5 time points, 0.25 s apart (its own: its t axis: 250 "
        "millisecond)"
    )
    assert said[1].startswith(f"cells.ome.zarr: pyramid level {level} of 2") and len(said) == 2


def test_an_omezarr_t_axis_of_one_entry_converts_as_3d(tmp_path):
    labels = moving_cube((16, 12, 8), count=1, start=(2, 2, 2), size=4)
    source = write_zarr_series(tmp_path / "one.ome.zarr", labels, "ngff04", True)
    convert(source, tmp_path / "out", ConvertOptions(smooth=0.0))
    m = read_manifest(tmp_path / "out")
    assert m.time_points is None and m.structures[0].file == "structures/1_label_1.vdb"


# -- a series of 3D files ------------------------------------------------------------------------


def write_files(folder: Path, labels: np.ndarray, numbers: list[int]) -> list[Path]:
    """One 3D NIfTI per time point, ``seg_t<number>.nii.gz``."""
    folder.mkdir(exist_ok=True)
    files = []
    for t, number in enumerate(numbers):
        path = folder / f"seg_t{number}.nii.gz"
        nib.save(nib.Nifti1Image(labels[..., t], AFFINE), str(path))
        files.append(path)
    return files


def test_a_quoted_pattern_converts_the_files_in_natural_order(tmp_path, capsys):
    labels = moving_cube(count=T)
    write_files(tmp_path / "in", labels, [1, 2, 3, 10, 20])  # t10 after t3: natural order
    pattern = str(tmp_path / "in" / "seg_t*.nii.gz")
    code, _, err = run(capsys, "convert", pattern, "-o", str(tmp_path / "out"), "--smooth", "0")
    assert code == 0, err
    check_moving(tmp_path / "out", nifti_world(labels))
    assert "seg_t*.nii.gz: file series of 5 time points, 1 s apart (the default: 3D files " in err
    m = read_manifest(tmp_path / "out")
    assert m.time_points == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert m.source_path == str((tmp_path / "in" / "seg_t*.nii.gz").resolve())


def test_files_the_shell_expanded_convert_as_the_pattern_does(tmp_path, capsys):
    labels = moving_cube(count=T)
    files = write_files(tmp_path / "in", labels, [1, 2, 3, 10, 20])
    shell_order = sorted(str(f) for f in files)  # the shell's: seg_t1, seg_t10, seg_t2, ...
    args = ["convert", *shell_order, "-o", str(tmp_path / "out"), "--smooth", "0"]
    code, _, err = run(capsys, *args, "--time-step", "0.1")
    assert code == 0, err
    check_moving(tmp_path / "out", nifti_world(labels))
    m = read_manifest(tmp_path / "out")
    assert m.time_points == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert m.source_path == str((tmp_path / "in" / "seg_t*.nii.gz").resolve())
    assert "0.1 s apart (--time-step)" in err


# -- a label that vanishes, meshes -------------------------------------------------------------


def vanishing(count: int = T) -> np.ndarray:
    """The moving cube (label 1) and a still block (label 2) absent at time point 3."""
    labels = moving_cube(count=count)
    labels[10:13, 8:11, 5:8, :] = 2
    labels[..., 3][labels[..., 3] == 2] = 0
    return labels


@pytest.mark.parametrize("level_set", [False, True])
def test_a_vanished_label_keeps_an_empty_grid_file_of_the_same_name(tmp_path, level_set):
    source = write_nifti_4d(tmp_path / "v.nii.gz", vanishing())
    convert(source, tmp_path / "out", ConvertOptions(smooth=0.0, level_set=level_set))
    m = read_manifest(tmp_path / "out")
    block = m.structure(2)
    assert block.time_points == [0, 1, 2, 4] and m.structure(1).time_points == list(range(T))
    sizes = [grid_file(tmp_path / "out", 2, t).stat().st_size for t in range(T)]
    assert block.file_bytes_series == sizes and block.file_bytes == sizes[0]
    empty, full = (
        read_grids(grid_file(tmp_path / "out", 2, 3)),
        read_grids(grid_file(tmp_path / "out", 2, 2)),
    )
    assert [g.name for g in empty] == [g.name for g in full] == block.grids
    assert block.grids == (["density", "surface"] if level_set else ["density"])
    assert [g.gridClass for g in empty] == [g.gridClass for g in full]
    assert all(g.activeVoxelCount() == 0 for g in empty)
    for a, b in zip(empty, full, strict=True):
        for ijk in ((0, 0, 0), (3, 1, 2)):
            assert np.allclose(a.transform.indexToWorld(ijk), b.transform.indexToWorld(ijk))
        assert a["label"] == 2 and a["voxel_count"] == 0 and a["time_point"] == 3
    assert active_world(grid_file(tmp_path / "out", 2, 4)).shape == (27, 3)
    check_grid_files(tmp_path / "out", m)


def test_every_file_of_a_series_is_checked_against_its_recorded_size(tmp_path):
    source = write_nifti_4d(tmp_path / "v.nii.gz", vanishing())
    convert(source, tmp_path / "out")
    damaged = grid_file(tmp_path / "out", 2, 4)
    damaged.write_bytes(damaged.read_bytes()[:-10])
    with pytest.raises(InputError, match=r"2_label_2_0004\.vdb is damaged"):
        check_grid_files(tmp_path / "out", read_manifest(tmp_path / "out"))
    damaged.unlink()
    with pytest.raises(InputError, match=r"grid file is missing: .*2_label_2_0004\.vdb"):
        check_grid_files(tmp_path / "out", read_manifest(tmp_path / "out"))


@pytest.mark.parametrize("fmt", ["ply", "glb"])
def test_meshes_are_one_file_per_time_point(tmp_path, fmt):
    labels = vanishing()
    source = write_nifti_4d(tmp_path / "v.nii.gz", labels)
    options = ConvertOptions(smooth=0.0, meshes=MeshOptions(fmt, smoothing=0))
    convert(source, tmp_path / "out", options)
    m = read_manifest(tmp_path / "out")
    assert m.mesh_format == fmt
    if fmt == "glb":
        expected = {1: [f"meshes/atlas_{t:04d}.glb" for t in range(T)]}
        expected[2] = [f if t != 3 else None for t, f in enumerate(expected[1])]
    else:
        expected = {
            n: [f"meshes/{n}_label_{n}_{t:04d}.ply" if (n, t) != (2, 3) else None for t in range(T)]
            for n in (1, 2)
        }
    for label, files in expected.items():
        s = m.structure(label)
        assert s.mesh_file_series == files and s.mesh_file == files[0] and s.triangle_count > 0
    written = sorted(p.relative_to(tmp_path / "out").as_posix()
                     for p in (tmp_path / "out" / "meshes").iterdir())  # fmt: skip
    assert written == sorted({f for files in expected.values() for f in files if f})
    if fmt == "ply":  # each time point's mesh encloses that time point's cube
        for t in (0, 4):
            (mesh,) = read_mesh_file(tmp_path / "out" / expected[1][t]).values()
            world = nifti_world(labels)[t]
            lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
            assert np.all(lo <= world.min(0)) and np.all(hi >= world.max(0))
            assert np.all(hi - lo <= np.ptp(world, axis=0) + np.array([0.5, 1.0, 2.0]) + 1e-6)

"""A series of 3D files and what is refused: natural order, one geometry for every file (a file
of another is refused in one line naming it and what differs), the options that make no sense
for a series, one name and colour per label across time, and ``label-volumes info`` on a series
(converted or not)."""

from __future__ import annotations

import json
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

from label_volumes.convert.colors import distinct_colors
from label_volumes.convert.errors import InputError
from label_volumes.convert.manifest import read_manifest, time_point_file
from label_volumes.convert.pipeline import ConvertOptions, convert, iter_convert
from label_volumes.convert.series.sources import expand, natural_key, open_series, pattern_of

from fields import moving_cube
from helpers import run

AFFINE = np.diag([0.5, 0.5, 1.0, 1.0])


def write_series(folder: Path, labels: np.ndarray, affine=AFFINE, name="seg_t{}.nii.gz"):
    folder.mkdir(exist_ok=True)
    paths = []
    for t in range(labels.shape[3]):
        paths.append(folder / name.format(t))
        nib.save(nib.Nifti1Image(labels[..., t], affine), str(paths[-1]))
    return paths


def test_natural_order_puts_t2_before_t10():
    names = ["seg_t10.nii", "seg_t2.nii", "seg_t1.nii", "seg_t100.nii", "seg_t9.nii"]
    assert sorted(names, key=natural_key) == [
        "seg_t1.nii", "seg_t2.nii", "seg_t9.nii", "seg_t10.nii", "seg_t100.nii"
    ]  # fmt: skip
    assert sorted(["b/x2", "a/x10", "a/x9"], key=natural_key) == ["a/x9", "a/x10", "b/x2"]


def test_a_pattern_matches_label_fields_only_in_natural_order(tmp_path):
    write_series(tmp_path, moving_cube(count=12))
    (tmp_path / "seg_t.json").write_text("{}")  # not a label field: left out
    found = expand(tmp_path / "seg_t*")
    assert [p.name for p in found] == [f"seg_t{t}.nii.gz" for t in range(12)]
    assert pattern_of(found) == tmp_path / "seg_t*.nii.gz"
    assert pattern_of([tmp_path / "a1.nii", tmp_path / "sub" / "a2.nii"]) == tmp_path / "a1.nii"


def test_time_points_follow_the_numbers_not_the_names(tmp_path):
    labels = moving_cube((24, 20, 10), count=11)
    write_series(tmp_path / "in", labels)
    convert(tmp_path / "in" / "seg_t*.nii.gz", tmp_path / "out", ConvertOptions(smooth=0.0))
    m = read_manifest(tmp_path / "out")
    (s,) = m.structures
    lo = [np.asarray(s.bbox_world[0])]
    # the cube starts at i = 2 + t: time point 10 (seg_t10) is the last, not the third
    assert np.allclose(s.bbox_world[1][0], (2 + 10 + 2) * 0.5) and np.allclose(lo[0][0], 1.0)
    assert len(m.time_points) == 11 and s.file_bytes_series is not None


@pytest.mark.parametrize(
    ("change", "differs"),
    [
        ({"affine": np.diag([0.5, 0.5, 2.0, 1.0])},
         "spacing 0.5, 0.5, 2 mm where it has 0.5, 0.5, 1 mm"),
        ({"shape": (16, 12, 9)}, "dims 16x12x9 where it has 16x12x10"),
        ({"affine": AFFINE + np.array([[0, 0, 0, 1.0]] + [[0] * 4] * 3)},
         "origin 1, 0, 0 mm where it has 0, 0, 0 mm"),
        ({"affine": np.diag([0.5, -0.5, 1.0, 1.0])}, "direction 1, 0, 0, 0, -1, 0, 0, 0, 1 where"),
    ],
)  # fmt: skip
def test_a_file_of_another_geometry_is_refused_in_one_line_naming_it(
    tmp_path, capsys, change, differs
):
    paths = write_series(tmp_path, moving_cube(count=4))
    shape = change.get("shape", (16, 12, 10))
    odd = np.zeros(shape, np.uint8)
    odd[1:3, 1:3, 1:3] = 1
    nib.save(nib.Nifti1Image(odd, change.get("affine", AFFINE)), str(paths[2]))
    pattern = str(tmp_path / "seg_t*.nii.gz")
    code, _, err = run(capsys, "convert", pattern, "-o", str(tmp_path / "out"))
    assert code == 1 and not (tmp_path / "out").exists()
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"label-volumes: error: {paths[2]}: not the geometry of the ")
    assert "series' first file seg_t0.nii.gz: " in lines[0] and differs in lines[0]


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--time-step", "0"], 2, "--time-step 0.0: must be a positive number of seconds"),
        (["--time-step", "nan"], 2, "must be a positive number of seconds"),
        (["--combined"], 2, "is a label field over time, whose structures come and go"),
        (["--level", "1"], 2, "--level and --voxel-size choose an OME-Zarr pyramid level"),
    ],
)
def test_options_that_do_not_fit_a_series_are_refused(tmp_path, capsys, args, code, message):
    write_series(tmp_path, moving_cube(count=2))
    pattern = str(tmp_path / "seg_t*.nii.gz")
    got, _, err = run(capsys, "convert", pattern, "-o", str(tmp_path / "out"), *args)
    assert got == code and message in err, err
    assert not (tmp_path / "out").exists()


def test_time_step_for_a_3d_field_and_patterns_matching_nothing_are_refused(tmp_path, capsys):
    path = write_series(tmp_path, moving_cube(count=1))[0]
    code, _, err = run(capsys, "convert", str(path), "-o", str(tmp_path / "o"), "--time-step", "2")
    assert code == 2 and f"--time-step is for label fields over time; {path} is 3D" in err
    code, _, err = run(capsys, "convert", str(tmp_path / "none_*.nii"), "-o", str(tmp_path / "o"))
    assert code == 1 and "none_*.nii: the pattern matches no label field" in err


def test_a_time_point_of_background_alone_is_a_time_point(tmp_path):
    labels = moving_cube(count=4)
    labels[..., 1] = 0
    write_series(tmp_path / "in", labels)
    convert(tmp_path / "in" / "seg_t*.nii.gz", tmp_path / "out")
    (s,) = read_manifest(tmp_path / "out").structures
    assert s.time_points == [0, 2, 3]
    empty = np.zeros_like(labels)
    write_series(tmp_path / "zero", empty)
    with pytest.raises(InputError, match="holds only background"):
        convert(tmp_path / "zero" / "seg_t*.nii.gz", tmp_path / "out2")


def test_a_label_keeps_one_name_and_colour_across_time(tmp_path):
    """Labels first seen later get the generated colours that follow those already given."""
    labels = np.zeros((8, 8, 8, 3), np.uint8)
    labels[1, 1, 1, :] = 5  # throughout
    labels[3, 3, 3, 1:] = 9  # from time point 1
    labels[5, 5, 5, 2] = 2  # at time point 2 only
    write_series(tmp_path / "in", labels)
    table = tmp_path / "colors.txt"
    table.write_text("9,nine,255,0,0\n")
    warned: list[str] = []
    options = ConvertOptions(colors=table)
    convert(tmp_path / "in" / "seg_t*.nii.gz", tmp_path / "out", options, warn=warned.append)
    m = read_manifest(tmp_path / "out")
    colors = distinct_colors(2, [(1.0, 0.0, 0.0)])  # 5 first, then 2 (seen later)
    assert [(s.label, s.name) for s in m.structures] == [
        (2, "label_2"),
        (5, "label_5"),
        (9, "nine"),
    ]
    assert m.structure(5).color == pytest.approx(list(colors[0]))
    assert m.structure(2).color == pytest.approx(list(colors[1]))
    assert m.structure(9).color == [1.0, 0.0, 0.0]
    assert [s.time_points for s in m.structures] == [[2], [0, 1, 2], [1, 2]]
    assert any("label 5 is in the volume but not in colour table" in w for w in warned)
    for s in m.structures:
        for t in range(3):
            assert (tmp_path / "out" / time_point_file(s.file, t)).is_file()


def test_labels_chosen_for_a_series(tmp_path):
    labels = moving_cube(count=3)
    labels[0, 0, 0, :] = 7
    write_series(tmp_path / "in", labels)
    warned: list[str] = []
    options = ConvertOptions(labels={7, 8})
    convert(tmp_path / "in" / "seg_t*.nii.gz", tmp_path / "out", options, warn=warned.append)
    assert [s.label for s in read_manifest(tmp_path / "out").structures] == [7]
    assert warned == ["1 labels asked for do not occur in the volume: 8"]


def test_a_static_field_writes_no_time_fields(tmp_path):
    path = write_series(tmp_path, moving_cube(count=1))[0]
    assert open_series(path) is None
    convert(path, tmp_path / "out")
    data = json.loads((tmp_path / "out" / "atlas.json").read_text())
    assert data["time_points"] is None and data["time_unit"] is None
    (s,) = data["structures"]
    assert s["time_points"] is None and s["file_bytes_series"] is None
    assert s["mesh_file_series"] is None and s["file"] == "structures/1_label_1.vdb"


def test_info_shows_the_time_points_of_a_series(tmp_path, capsys):
    write_series(tmp_path / "in", moving_cube((24, 20, 10), count=12))
    pattern = str(tmp_path / "in" / "seg_t*.nii.gz")
    assert (
        run(capsys, "convert", pattern, "-o", str(tmp_path / "out"), "--time-step", "0.5")[0] == 0
    )
    code, out, _ = run(capsys, "info", str(tmp_path / "out"))
    assert code == 0 and "12 time points (s): 0, 0.5, 1, 1.5, ..., 4, 4.5, 5, 5.5" in out
    code, out, _ = run(capsys, "info", str(tmp_path / "out"), "--json")
    doc = json.loads(out)
    assert doc["time_points"][-1] == 5.5 and doc["time_unit"] == "s"
    assert doc["structures"][0]["time_points"] == list(range(12))
    code, out, err = run(capsys, "info", pattern)  # not converted: read a time point at a time
    assert code == 0 and "file series label field, not converted" in out, err
    assert "12 time points (s): 0, 1, 2, 3, ..., 8, 9, 10, 11" in out
    # the structure's row: the largest count of a time point, not their sum
    assert out.splitlines()[-1].split()[:2] == ["1", "27"]
    files = sorted(str(p) for p in (tmp_path / "in").iterdir())
    code, out, _ = run(capsys, "info", *files, "--json")
    assert json.loads(out)["structures"][0]["bbox_world"] == doc["structures"][0]["bbox_world"]


def test_a_series_cancelled_half_way_leaves_nothing(tmp_path):
    write_series(tmp_path / "in", moving_cube(count=4))
    steps = iter_convert(tmp_path / "in" / "seg_t*.nii.gz", tmp_path / "out")
    done = [next(steps) for _ in range(4)]
    assert done[0] == (0, 4, "reading time point 0") and any(d[0] == 1 for d in done)
    steps.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]

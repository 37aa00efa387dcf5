"""`label-volumes convert` from the shell: exit codes, messages, untouched output on errors."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from label_volumes.cli import main
from label_volumes.convert.errors import InputError

from helpers import COLORS, SAMPLE, SAMPLE_COLORS, SAMPLE_LABELS, run


def test_python_m_converts_and_prints_a_summary(tmp_path):
    out = tmp_path / "atlas"
    proc = subprocess.run(
        [sys.executable, "-m", "label_volumes", "convert", SAMPLE, "--colors", COLORS, "-o", out],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    summary = re.fullmatch(
        rf"wrote 12 structures, 102386 voxels, (\d+\.\d) MB to {re.escape(str(out))} in \d+\.\d s",
        last,
    )
    assert summary, last
    on_disk = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    assert float(summary[1]) == pytest.approx(on_disk, abs=0.051)  # what the folder holds
    assert "[" not in proc.stderr  # no progress bar when not on a terminal
    assert (out / "atlas.json").is_file()


def _last_error_line(err: str) -> str:
    """The one error line: asserts there is exactly one line and no traceback."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("label-volumes: error: ")
    return lines[0].removeprefix("label-volumes: error: ")


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda t: [str(t / "missing.mha")], r"missing\.mha: no such file$"),
        (lambda t: [str(t / "x.png")], r"x\.png: unknown label field type \(expected one of"),
        (lambda t: [SAMPLE, "--colors", str(t / "none.txt")], r"colour table not found: .*none"),
        (lambda t: [SAMPLE, "--labels", "999"], r"^none of the labels asked for with --labels"),
    ],
)
def test_bad_input_gives_one_line_exit_1_and_no_output(tmp_path, capsys, make_args, message):
    args = make_args(tmp_path)
    if args[0].endswith(".png"):
        (tmp_path / "x.png").write_bytes(b"\x89PNG")
    code, _, err = run(capsys, "convert", *args, "-o", str(tmp_path / "out"))
    assert code == 1
    assert re.search(message, _last_error_line(err)), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--smooth", "nan"], "--smooth nan: give 0 (hard edges) or a sigma in voxels up to 10"),
        (["--smooth", "inf"], "--smooth inf: give 0 (hard edges) or a sigma in voxels up to 10"),
        (["--smooth", "-1"], "--smooth -1: give 0 (hard edges) or a sigma in voxels up to 10"),
        (["--smooth", "1e9"], "--smooth 1e+09: give 0 (hard edges) or a sigma in voxels up to 10"),
        (["--labels", "1,abc"], "--labels: 'abc' is not a label or a range like 10-20"),
        (["--labels", "5-x"], "--labels: '5-x' is not a label or a range like 10-20"),
        (["--labels", "9-3"], "--labels: the range '9-3' runs backwards"),
        (["--labels", "0,4"], "--labels: 0 is the background, not a structure"),
        (["--labels="], "--labels: empty list (give labels like 1,4,10-20)"),
        (
            ["--labels", "1-99999999999"],
            "--labels: the range '1-99999999999' spans more than 1,000,000 labels",
        ),
    ],
)
def test_bad_arguments_give_one_line_exit_2_and_no_output(tmp_path, capsys, args, message):
    code, _, err = run(capsys, "convert", SAMPLE, *args, "-o", str(tmp_path / "out"))
    assert code == 2
    assert _last_error_line(err) == message
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "name"),
    [(["-o", ""], "-o/--output"), (["-o", "out", "--colors", ""], "--colors"), ([], "input")],
)
def test_empty_path_is_refused_not_read_as_the_current_folder(tmp_path, capsys, args, name):
    source = [] if name == "input" else [SAMPLE]
    if name == "input":
        args = ["", "-o", str(tmp_path / "out")]
    code, _, err = run(capsys, "convert", *source, *args)
    assert code == 2
    assert err.strip().splitlines() == [
        f"label-volumes convert: error: argument {name}: an empty path "
        "(see label-volumes convert --help)"
    ]
    assert list(tmp_path.iterdir()) == []


def test_a_folder_given_as_input_is_named_a_folder(tmp_path, capsys):
    folder = tmp_path / "scans"
    folder.mkdir()
    (folder / "b.nii.gz").write_bytes(b"")
    (folder / "a.mha").write_bytes(b"")
    (folder / "notes.txt").write_text("x")
    code, _, err = run(capsys, "convert", str(folder), "-o", str(tmp_path / "out"))
    assert code == 1
    line = _last_error_line(err)
    assert (
        line == f"{folder} is a folder, not a label field: give one of its files (a.mha, b.nii.gz)"
    )
    (folder / "a.mha").unlink()
    (folder / "b.nii.gz").unlink()
    code, _, err = run(capsys, "convert", str(folder), "-o", str(tmp_path / "out"))
    assert _last_error_line(err).startswith(f"{folder} is a folder, not a label field file (.mha")
    assert not (tmp_path / "out").exists()


def test_a_converted_folder_given_as_input_says_to_render_it(tmp_path, capsys):
    atlas = tmp_path / "atlas"
    assert run(capsys, "convert", SAMPLE, "-o", str(atlas), "--labels", "40")[0] == 0
    code, _, err = run(capsys, "convert", str(atlas), "-o", str(tmp_path / "again"))
    assert code == 1
    assert _last_error_line(err) == (
        f"{atlas} is a folder already converted (it holds atlas.json): render it with "
        f"'label-volumes render {atlas}', or use Load Atlas in Blender"
    )


def test_a_damaged_brainglobe_folder_names_the_file(tmp_path, capsys):
    folder = tmp_path / "allen_mouse_25um_v1.2"
    folder.mkdir()
    for name in ("annotation.tiff", "reference.tiff", "structures.json", "metadata.json"):
        (folder / name).write_bytes(b"")
    code, _, err = run(capsys, "convert", str(folder), "-o", str(tmp_path / "out"))
    assert code == 1
    line = _last_error_line(err)
    assert line.startswith(f"{folder}/metadata.json: cannot read (Expecting value")


def test_bad_table_line_names_file_and_line(tmp_path, capsys):
    table = tmp_path / "colors.txt"
    table.write_text("0,background,0,0,0\n2,cortex,10,20,30\n3,wm,10,twenty,30\n")
    code, _, err = run(capsys, "convert", SAMPLE, "--colors", str(table), "-o", str(tmp_path / "o"))
    assert code == 1
    assert _last_error_line(err) == f"{table}:3: green value 'twenty' is not a number"


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    code, _, err = run(capsys, "convert", SAMPLE, "-o", str(out))
    assert code == 1
    assert _last_error_line(err) == f"output folder is not empty: {out} (use --force to replace it)"
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    code, stdout, _ = run(capsys, "convert", SAMPLE, "-o", str(out), "--force", "--labels", "40")
    assert code == 0 and "wrote 1 structures" in stdout
    assert not (out / "mine.txt").exists()


def test_output_impossible_to_create(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = run(capsys, "convert", SAMPLE, "-o", str(blocker / "out"))
    assert code == 1  # said "File exists"
    assert _last_error_line(err) == (
        f"cannot create the output folder {blocker / 'out'}: {blocker} is a file, not a folder"
    )
    assert blocker.read_text() == "not a folder"


def test_warnings_name_labels_missing_from_the_table(tmp_path, capsys):
    table = tmp_path / "partial.txt"
    table.write_text("2,cortex_left,200,10,10\n999,nowhere,1,2,3\n")
    code, _, err = run(
        capsys,
        "convert",
        SAMPLE,
        "--colors",
        str(table),
        "-o",
        str(tmp_path / "o"),
        "--labels",
        "2,3",
    )
    assert code == 0
    warnings = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert warnings == [
        "warning: label 3 is in the volume but not in colour table partial.txt; "
        "named 'label_3' with a generated colour",
        "warning: 1 colour table entry is not in the volume (labels 999); skipped",
    ]


def test_debug_shows_the_traceback(tmp_path, capsys):
    with pytest.raises(InputError, match=r"missing\.mha: no such file$"):
        main(["convert", str(tmp_path / "missing.mha"), "-o", str(tmp_path / "o"), "--debug"])


def test_bad_arguments_exit_2(capsys):
    code, _, err = run(capsys, "convert", SAMPLE)
    assert code == 2
    assert err.strip().splitlines() == [
        "label-volumes convert: error: the following arguments are required: -o/--output "
        "(see label-volumes convert --help)"
    ]


@pytest.mark.parametrize("which", ["input", "colors"])
def test_force_never_replaces_a_folder_holding_the_inputs(tmp_path, capsys, which):
    """`-o . --force` beside the label field would have deleted it (and all else in the folder)."""
    folder = tmp_path / "work"
    folder.mkdir()
    labels = folder / "labels.mha"
    labels.write_bytes(SAMPLE_LABELS.read_bytes())
    colors = folder / "colors.txt"
    colors.write_text(SAMPLE_COLORS.read_text())
    (folder / "notes.txt").write_text("mine")
    source = labels if which == "input" else SAMPLE_LABELS
    what = f"label field {labels}" if which == "input" else f"colour table {colors}"
    args = ["convert", str(source), "--colors", str(colors), "-o", str(tmp_path), "--force"]
    code, _, err = run(capsys, *args)
    assert code == 2
    assert _last_error_line(err) == (
        f"-o {tmp_path}: the output folder holds the {what}, which replacing it would delete; "
        "choose another output folder"
    )
    assert sorted(p.name for p in folder.iterdir()) == ["colors.txt", "labels.mha", "notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]


def test_argument_errors_are_one_line_naming_the_sub_command(capsys, tmp_path):
    """argparse printed the whole 20-line usage, and the top-level one for unknown options."""
    out = str(tmp_path / "x.png")
    for args, message in (
        (["render", str(SAMPLE_LABELS), "-o", out, "--size", "128"], "argument --size"),
        (["render", str(SAMPLE_LABELS), "-o", out, "--smooth", "nan"], "unrecognized arguments"),
        (["mesh", str(SAMPLE_LABELS), "-o", out, "--format", "fbx"], "argument --format"),
    ):
        code, _, err = run(capsys, *args)
        assert code == 2
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"label-volumes {args[0]}: error: {message}")
        assert lines[0].endswith(f"(see label-volumes {args[0]} --help)")


def test_sigterm_mid_conversion_leaves_nothing(tmp_path):
    """A batch system's cancel (SIGTERM) left a hidden .partial folder of hundreds of MB."""
    import signal
    import subprocess
    import sys
    import time

    import nibabel as nib

    import fields

    field = tmp_path / "cells.nii.gz"
    nib.save(nib.Nifti1Image(fields.cells(n=160, count=4000), np.eye(4)), str(field))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "label_volumes", "convert", str(field), "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    # once grids are being written (a signal during the import of OpenVDB's module is lost
    # in the import machinery: the conversion then completes, atomically)
    while not list(tmp_path.glob(".out.partial*/structures/*.vdb")):
        assert time.monotonic() < deadline, "the conversion never started writing"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, err)
    assert err.strip().splitlines()[-1] == "label-volumes: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cells.nii.gz"]

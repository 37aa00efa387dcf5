"""`label-volumes convert` from the shell: exit codes, messages, untouched output on errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from label_volumes.cli import main

from conftest import DATA

SAMPLE = str(DATA / "sample_labels.mha")
COLORS = str(DATA / "sample_colors.txt")


def run(capsys, *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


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
    assert last.startswith("wrote 12 structures, 102386 voxels,") and "MB" in last
    assert "[" not in proc.stderr  # no progress bar when not on a terminal
    assert (out / "atlas.json").is_file()


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda t: [str(t / "missing.mha")], "not found|does not exist|no such"),
        (lambda t: [str(t / "x.png")], "unknown label field type"),
        (lambda t: [SAMPLE, "--colors", str(t / "none.txt")], "colour table not found"),
        (lambda t: [SAMPLE, "--labels", "5-x"], "--labels"),
        (lambda t: [SAMPLE, "--labels", "999"], "none of the labels"),
        (lambda t: [SAMPLE, "--smooth", "-1"], "--smooth"),
    ],
)
def test_bad_input_gives_one_line_and_no_output(tmp_path, capsys, make_args, message):
    args = make_args(tmp_path)
    if args[0].endswith(".png"):
        (tmp_path / "x.png").write_bytes(b"\x89PNG")
    code, _, err = run(capsys, "convert", *args, "-o", str(tmp_path / "out"))
    assert code == 1
    lines = err.strip().splitlines()
    assert lines[-1].startswith("label-volumes: error: ")
    assert "Traceback" not in err
    import re

    assert re.search(message, lines[-1], re.IGNORECASE), lines[-1]
    assert not (tmp_path / "out").exists()


def test_bad_table_line_names_file_and_line(tmp_path, capsys):
    table = tmp_path / "colors.txt"
    table.write_text("0,background,0,0,0\n2,cortex,10,20,30\n3,wm,10,twenty,30\n")
    code, _, err = run(capsys, "convert", SAMPLE, "--colors", str(table), "-o", str(tmp_path / "o"))
    assert code == 1
    assert "colors.txt:3:" in err.strip().splitlines()[-1]


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    code, _, err = run(capsys, "convert", SAMPLE, "-o", str(out))
    assert code == 1 and "--force" in err
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    code, stdout, _ = run(capsys, "convert", SAMPLE, "-o", str(out), "--force", "--labels", "40")
    assert code == 0 and "wrote 1 structures" in stdout
    assert not (out / "mine.txt").exists()


def test_output_impossible_to_create(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = run(capsys, "convert", SAMPLE, "-o", str(blocker / "out"))
    assert code == 1 and "cannot create" in err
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
    assert "label 3" in err or "3" in err
    assert "999" in err


def test_debug_shows_the_traceback(tmp_path, capsys):
    with pytest.raises(Exception, match=r"not found|does not exist|no such"):
        main(["convert", str(tmp_path / "missing.mha"), "-o", str(tmp_path / "o"), "--debug"])


def test_bad_arguments_exit_2(capsys):
    code, _, err = run(capsys, "convert", SAMPLE)
    assert code == 2 and "-o" in err

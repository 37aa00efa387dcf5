"""Colour tables: every dialect read_color_table recognises (seed CSV, Slicer, FreeSurfer,
ITK-SNAP) and every error it reports, with the file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.errors import ColorTableError, LabelVolumesError
from label_volumes.convert.tables.read import ColorTable, TableEntry, read_color_table

SEED_COLORS = Path(__file__).resolve().parents[2] / "shared/seed/nac_brain_atlas/colorfile.txt"


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def assert_error(path: Path, line: int | None, *words: str) -> str:
    with pytest.raises(ColorTableError) as info:
        read_color_table(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line if line is not None else ''}"), message
    assert "\n" not in message
    # the words are looked for in the reason only, after "path:line: ": the file's own name
    # ("noname.csv", "negative.csv") must not supply them
    where, reason = message[len(str(path)) + 1 :].split(": ", 1)
    assert where.isdigit(), message
    for word in words:
        assert word.lower() in reason.lower(), message
    return message


def srgb(r: int, g: int, b: int) -> tuple[float, float, float]:
    return (r / 255, g / 255, b / 255)


# --------------------------------------------------------------------------------------------
# Dialects

SEED_TEXT = """\
0,background,0,0,0
1,white_matter,245,245,245
2,left_lateral_ventricle,88,106,215
"""

SLICER_TEXT = """\
# Color table file /tmp/GenericAnatomyColors.ctbl
# 3 values
0 Background 0 0 0 0
1 tissue 128 174 128 255
2 bone 241 214 145 255
"""

FREESURFER_TEXT = """\
#$Id: FreeSurferColorLUT.txt,v 1.105 2015/07/29 18:10:28 greve Exp $

#No. Label Name:                            R   G   B   A

0   Unknown                                 0   0   0   0
1   Left-Cerebral-Exterior                  70  130 180 0
2   Left-Cerebral-White-Matter              245 245 245 0
"""

ITKSNAP_TEXT = """\
################################################
# ITK-SnAP Label Description File
# File format:
# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
# Fields:
#    IDX:   Zero-based index
#    -A--:  Label transparency (0.00 .. 1.00)
################################################
    0     0    0    0        0  0  0    "Clear Label"
    1   255    0    0        1  1  1    "Label 1"
    2     0  255    0      0.5  1  1    "Left  hippocampus, head"
"""


def test_seed_csv(tmp_path):
    table = read_color_table(write(tmp_path, "colors.txt", SEED_TEXT))
    assert type(table) is ColorTable and table.dialect == "seed"
    assert table.entries == {
        0: TableEntry(0, "background", (0.0, 0.0, 0.0), 1),
        1: TableEntry(1, "white_matter", srgb(245, 245, 245), 2),
        2: TableEntry(2, "left_lateral_ventricle", srgb(88, 106, 215), 3),
    }


@pytest.mark.parametrize(
    "header", ["index,name,r,g,b", "label,name,R,G,B", "Index, Name, Red, Green, Blue"]
)
def test_seed_csv_header_row(tmp_path, header):
    table = read_color_table(write(tmp_path, "colors.csv", header + "\n" + SEED_TEXT))
    assert table.dialect == "seed"
    assert len(table.entries) == 3
    assert table.entries[1].line == 3


def test_seed_csv_rgba_quotes_comments_crlf(tmp_path):
    text = (
        "# a comment\r\n"
        "index,name,R,G,B,A\r\n"
        '1,"left, thalamus",0,118,14,255\r\n'
        "\r\n"
        "2,'right thalamus',1,2,3,0\r\n"
    )
    table = read_color_table(write(tmp_path, "rgba.csv", text))
    assert table.dialect == "seed"
    assert table.entries[1].name == "left, thalamus"
    assert table.entries[1].color == srgb(0, 118, 14)
    assert table.entries[2].name == "right thalamus"
    assert table.entries[2].line == 5


def test_seed_csv_with_bom(tmp_path):
    path = write(tmp_path, "bom.csv", b"\xef\xbb\xbfindex,name,r,g,b\n1,a,1,2,3\n")
    assert read_color_table(path).entries[1].name == "a"


@pytest.mark.parametrize(
    ("name", "text", "dialect", "entry"),
    [
        ("anatomy.txt", SLICER_TEXT, "slicer", TableEntry(1, "tissue", srgb(128, 174, 128), 4)),
        ("t.ctbl", "5\tfoo\t1\t2\t3\t0\n", "slicer", TableEntry(5, "foo", srgb(1, 2, 3), 1)),
        (
            "FreeSurferColorLUT.txt",
            FREESURFER_TEXT,
            "freesurfer",
            TableEntry(1, "Left-Cerebral-Exterior", srgb(70, 130, 180), 6),
        ),
    ],
    ids=["slicer", "slicer-ctbl-suffix-and-tabs", "freesurfer"],
)
def test_dialect_and_first_entry(tmp_path, name, text, dialect, entry):
    table = read_color_table(write(tmp_path, name, text))
    assert table.dialect == dialect
    assert table.entries[entry.label] == entry


def test_whitespace_dialect_by_alpha(tmp_path):
    fs = read_color_table(write(tmp_path, "a.txt", "1 a 1 2 3 0\n2 b 4 5 6 0\n"))
    assert fs.dialect == "freesurfer"
    slicer = read_color_table(write(tmp_path, "b.txt", "0 bg 0 0 0 0\n1 a 1 2 3 255\n"))
    assert slicer.dialect == "slicer"
    either = read_color_table(write(tmp_path, "c.txt", "1 a 1 2 3 100\n"))
    assert either.dialect == "slicer-or-freesurfer"
    assert either.entries[1].name == "a"


def test_itksnap(tmp_path):
    table = read_color_table(write(tmp_path, "labels.txt", ITKSNAP_TEXT))
    assert table.dialect == "itksnap"
    assert table.entries[0].name == "Clear Label"
    assert table.entries[1] == TableEntry(1, "Label 1", (1.0, 0.0, 0.0), 10)
    assert table.entries[2].name == "Left  hippocampus, head"
    assert table.entries[2].color == (0.0, 1.0, 0.0)


def test_itksnap_without_header_comment(tmp_path):
    text = '  7  10 20 30   1.0  1 0  "Some structure"\n'
    table = read_color_table(write(tmp_path, "snap.label", text))
    assert table.dialect == "itksnap"
    assert table.entries[7].name == "Some structure"


@pytest.mark.seed
def test_seed_real_file():
    path = SEED_COLORS
    if not path.is_file():
        pytest.skip("seed colour table not found in ../shared/seed/nac_brain_atlas")
    table = read_color_table(path)
    assert table.dialect == "seed"
    assert len(table.entries) == 150
    entry = table.entries[2]
    assert entry.name == "left_lateral_ventricle"
    assert entry.color == pytest.approx(srgb(88, 106, 215))
    assert entry.line == 3


# --------------------------------------------------------------------------------------------
# Errors


def test_missing_file(tmp_path):
    path = tmp_path / "nope.txt"
    with pytest.raises(ColorTableError) as info:
        read_color_table(path)
    assert str(info.value) == f"colour table not found: {path}"
    assert isinstance(info.value, LabelVolumesError) and info.value.exit_code == 1


def test_directory(tmp_path):
    with pytest.raises(ColorTableError) as info:
        read_color_table(tmp_path)
    assert str(info.value) == f"{tmp_path}: colour table is not a file"


@pytest.mark.parametrize("text", ["", "\n\n   \n", "# only\n# comments\n"])
def test_empty(tmp_path, text):
    assert_error(write(tmp_path, "empty.txt", text), None, "empty")


def test_header_only(tmp_path):
    assert_error(write(tmp_path, "h.csv", "index,name,r,g,b\n"), 1, "no entries")


def test_unrecognised(tmp_path):
    assert_error(write(tmp_path, "readme.txt", "# hi\nHello there\n"), 2, "unrecognised")


@pytest.mark.parametrize(
    ("name", "text", "line", "words"),
    [
        # seed CSV
        ("fields.csv", "1,a,1,2,3\n\n2,b,1,2\n", 3, ["fields", "found 4"]),
        ("fields7.csv", "1,a,1,2,3\n2,b,1,2,3,4,5\n", 2, ["found 7"]),
        ("index.csv", "1,a,1,2,3\nx1,b,1,2,3\n", 2, ["x1", "not an integer"]),
        ("float_index.csv", "1,a,1,2,3\n2.5,b,1,2,3\n", 2, ["not an integer"]),
        ("colour.csv", "1,a,1,2,3\n# c\n2,b,1,green,3\n", 3, ["green", "not a number"]),
        ("range.csv", "1,a,1,2,3\n2,b,1,256,3\n", 2, ["256", "0..255"]),
        ("negcolour.csv", "1,a,1,2,3\n2,b,-1,2,3\n", 2, ["-1", "0..255"]),
        ("alpha.csv", "1,a,1,2,3,255\n2,b,1,2,3,300\n", 2, ["alpha", "300"]),
        ("negative.csv", "1,a,1,2,3\n-4,b,1,2,3\n", 2, ["negative", "-4"]),
        ("noname.csv", "1,a,1,2,3\n2,,1,2,3\n", 2, ["name"]),
        ("nan.csv", "1,a,1,2,3\n2,b,nan,2,3\n", 2, ["finite"]),
        # Slicer / FreeSurfer
        ("fields.ctbl", "0 bg 0 0 0 0\n1 a 1 2 3 255 9\n", 2, ["found 7"]),
        ("fields_short.txt", "0 bg 0 0 0 0\n1 a 1 2\n", 2, ["found 4"]),
        ("index.ctbl", "0 bg 0 0 0 0\none a 1 2 3 255\n", 2, ["one", "integer"]),
        ("colour.ctbl", "0 bg 0 0 0 0\n\n\n1 a 1 2 x 255\n", 4, ["'x'", "number"]),
        ("range.ctbl", "0 bg 0 0 0 0\n1 a 1 2 3 256\n", 2, ["alpha", "256"]),
        ("rgbrange.ctbl", "0 bg 0 0 0 0\n1 a 999 2 3 255\n", 2, ["999", "0..255"]),
        ("negative.ctbl", "0 bg 0 0 0 0\n-1 a 1 2 3 255\n", 2, ["negative"]),
        # ITK-SNAP
        ("fields.label", '0 0 0 0 0 0 0 "Clear"\n1 1 2 3 1 1 "x"\n', 2, ["found 7"]),
        ("alpha.label", '0 0 0 0 0 0 0 "Clear"\n1 1 2 3 1.5 1 1 "x"\n', 2, ["alpha", "0..1"]),
        ("range.label", '0 0 0 0 0 0 0 "Clear"\n1 1 2 300 1 1 1 "x"\n', 2, ["300"]),
        ("quote.label", '0 0 0 0 0 0 0 "Clear"\n1 1 2 3 1 1 1 "x\n', 2, ["unterminated"]),
        ("vis.label", '0 0 0 0 0 0 0 "Clear"\n1 1 2 3 1 yes 1 "x"\n', 2, ["visibility"]),
    ],
)
def test_bad_lines(tmp_path, name, text, line, words):
    assert_error(write(tmp_path, name, text), line, *words)


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("dup.csv", "1,a,1,2,3\n# x\n2,b,1,2,3\n1,c,4,5,6\n"),
        ("dup.ctbl", "1 a 1 2 3 255\n# x\n2 b 1 2 3 255\n1 c 4 5 6 255\n"),
        ("dup.label", '1 1 2 3 1 1 1 "a"\n# x\n2 1 2 3 1 1 1 "b"\n1 4 5 6 1 1 1 "c"\n'),
    ],
)
def test_duplicate_index_names_both_lines(tmp_path, name, text):
    message = assert_error(write(tmp_path, name, text), 4, "duplicate")
    assert "line 1" in message


def test_binary_garbage(tmp_path):
    rng = np.random.default_rng(0)
    data = b"1,a,1,2,3\n" + bytes(rng.integers(128, 256, 64, dtype=np.uint8))
    assert_error(write(tmp_path, "garbage.csv", data), 2, "undecodable")


def test_nul_bytes(tmp_path):
    assert_error(write(tmp_path, "nul.bin", b"1,a,1,2,3\n2,b\x00\x01,1,2,3\n"), 2, "binary")


def test_latin1_is_undecodable(tmp_path):
    path = write(tmp_path, "latin1.csv", "1,a,1,2,3\n\n2,caf\xe9,1,2,3\n".encode("latin-1"))
    assert_error(path, 3, "undecodable")

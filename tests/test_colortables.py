"""Colour tables (every dialect, every error) and colour conversion."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert.colors import (
    distinct_colors,
    linear_to_srgb,
    rgb255_to_unit,
    srgb_to_linear,
)
from label_volumes.convert.colortables import ColorTable, TableEntry, read_color_table
from label_volumes.convert.errors import ColorTableError, LabelVolumesError
from label_volumes.convert.structures import resolve_structures, safe_name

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
    assert path.name in message
    if line is not None:
        assert f"{path}:{line}:" in message, message
    assert "\n" not in message
    for word in words:
        assert word.lower() in message.lower(), message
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
    assert isinstance(table, ColorTable)
    assert table.dialect == "seed"
    assert sorted(table.entries) == [0, 1, 2]
    entry = table.entries[2]
    assert entry == TableEntry(2, "left_lateral_ventricle", srgb(88, 106, 215), 3)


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
    with pytest.raises(ColorTableError, match="colour table not found") as info:
        read_color_table(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, LabelVolumesError)


def test_directory(tmp_path):
    with pytest.raises(ColorTableError, match="not a file"):
        read_color_table(tmp_path)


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


# --------------------------------------------------------------------------------------------
# resolve_structures


@pytest.fixture
def table(tmp_path) -> ColorTable:
    text = "0,background,0,0,0\n" + "".join(
        f"{i},structure_{i},{i * 20},{255 - i * 20},{(i * 37) % 256}\n" for i in range(1, 11)
    )
    return read_color_table(write(tmp_path, "table.csv", text))


def test_resolve_all_in_table(table):
    structures, warnings = resolve_structures(np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]), table)
    assert list(structures) == list(range(1, 11))
    assert structures[3] == ("structure_3", table.entries[3].color)
    assert warnings == []


def test_resolve_label_missing_from_table(table):
    structures, warnings = resolve_structures([0, 1, 2, 42, 7, 43], table)
    assert 0 not in structures
    assert list(structures) == [1, 2, 7, 42, 43]
    assert structures[42][0] == "label_42"
    assert structures[43][0] == "label_43"
    generated = [structures[42][1], structures[43][1]]
    assert generated[0] != generated[1]
    table_colors = [e.color for e in table.entries.values()]
    for color in generated:
        assert all(0.0 <= c <= 1.0 for c in color)
        assert min(math.dist(color, t) for t in table_colors) > 0.05
    assert warnings == [
        f"label {n} is in the volume but not in colour table table.csv; "
        f"named 'label_{n}' with a generated colour"
        for n in (42, 43)
    ] + ["7 colour table entries are not in the volume (labels 3, 4, 5, 6, 8, 9, 10); skipped"]


def test_resolve_unused_table_rows_one_warning(table):
    structures, warnings = resolve_structures([1, 2], table)
    assert list(structures) == [1, 2]
    assert warnings == [  # one line for all of them, background (0) not among them
        "8 colour table entries are not in the volume (labels 3, 4, 5, 6, 7, 8, 9, 10); skipped"
    ]


def test_resolve_many_missing_labels_summarised(table):
    structures, warnings = resolve_structures(range(100, 160), table)
    assert len(structures) == 60
    assert len(warnings) == 12  # ten named, one summary of the other 50, one of unused rows
    assert warnings[10] == (
        "50 more labels are in the volume but not in colour table table.csv (110, 111, 112, "
        "113, 114, 115, 116, 117, 118, 119, … (40 more)); named label_<n> with generated colours"
    )
    assert len({c for _, c in structures.values()}) == 60


def test_resolve_without_table():
    structures, warnings = resolve_structures({0, 3, 1}, None)
    assert structures[1][0] == "label_1"
    assert structures[3][0] == "label_3"
    assert structures[1][1] != structures[3][1]
    assert warnings == []


def test_resolve_segments():
    segments = {1: ("Liver", (0.9, 0.1, 0.1)), 2: ("Spleen", None)}
    structures, warnings = resolve_structures([1, 2, 5], None, segments)
    assert structures[1] == ("Liver", (0.9, 0.1, 0.1))
    assert structures[2][0] == "Spleen"
    assert math.dist(structures[2][1], (0.9, 0.1, 0.1)) > 0.05
    assert structures[5][0] == "label_5"
    assert warnings == ["1 label in the volume has no name in the image (5); named label_<n>"]


def test_resolve_table_wins_over_segments(table):
    segments = {1: ("Liver", (0.9, 0.1, 0.1)), 50: ("Kidney", (0.2, 0.3, 0.4))}
    structures, _ = resolve_structures([1, 50], table, segments)
    assert structures[1] == ("structure_1", table.entries[1].color)
    assert structures[50] == ("Kidney", (0.2, 0.3, 0.4))


def test_resolve_is_deterministic(table):
    assert resolve_structures([1, 77, 78], table) == resolve_structures([78, 1, 77], table)


# --------------------------------------------------------------------------------------------
# safe_name


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("left_lateral_ventricle", "left_lateral_ventricle"),
        ("Left-Cerebral-White-Matter", "left-cerebral-white-matter"),
        ("Label 1", "label_1"),
        ("Left  hippocampus, head", "left_hippocampus_head"),
        ("Ventrículo (izq.)", "ventriculo_izq"),
        ("../../etc/passwd", "etc_passwd"),
        ("", "unnamed"),
        ("***", "unnamed"),
        ("日本", "unnamed"),
    ],
)
def test_safe_name(name, expected):
    assert safe_name(name) == expected


def test_safe_name_length():
    result = safe_name("a" * 59 + " " + "b" * 100)
    assert len(result) <= 60
    assert result == "a" * 59
    assert len(safe_name("x" * 200)) == 60


# --------------------------------------------------------------------------------------------
# Colours


def test_srgb_known_values():
    assert srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-5)
    assert srgb_to_linear(0.0) == 0.0
    assert srgb_to_linear(1.0) == pytest.approx(1.0)
    assert srgb_to_linear(0.04045) == pytest.approx(0.04045 / 12.92)
    assert linear_to_srgb(0.21404114) == pytest.approx(0.5, abs=1e-6)
    assert linear_to_srgb(0.0031308) == pytest.approx(0.0031308 * 12.92)
    assert isinstance(srgb_to_linear(0.5), float)
    assert isinstance(linear_to_srgb(np.float32(0.5)), float)


def test_srgb_round_trip_arrays():
    values = np.linspace(0.0, 1.0, 1001)
    linear = srgb_to_linear(values)
    assert isinstance(linear, np.ndarray) and linear.shape == values.shape
    assert np.all(np.diff(linear) > 0)
    np.testing.assert_allclose(linear_to_srgb(linear), values, atol=1e-12)
    grid = values.reshape(7, 11, 13)
    assert srgb_to_linear(grid).shape == (7, 11, 13)
    assert srgb_to_linear((0.5, 1.0)) == pytest.approx((0.21404114, 1.0))


def test_rgb255_to_unit():
    assert rgb255_to_unit(255, 0, 51) == (1.0, 0.0, 0.2)
    assert all(isinstance(v, float) for v in rgb255_to_unit(1, 2, 3))


def min_pairwise(colors) -> float:
    return min(math.dist(a, b) for a, b in itertools.combinations(colors, 2))


@pytest.mark.parametrize("n", [2, 5, 12, 30])
def test_distinct_colors_distinct(n):
    colors = distinct_colors(n)
    assert len(colors) == n
    assert len(set(colors)) == n
    assert min_pairwise(colors) > {2: 0.4, 5: 0.3, 12: 0.15, 30: 0.1}[n]
    for color in colors:
        assert len(color) == 3
        assert all(0.0 <= c <= 1.0 for c in color)
        assert min(color) < 0.9  # not near white
        assert max(color) > 0.2  # not near black


def test_distinct_colors_deterministic_and_prefix_stable():
    assert distinct_colors(20) == distinct_colors(20)
    assert distinct_colors(8) == distinct_colors(20)[:8]
    assert distinct_colors(0) == []


def test_distinct_colors_avoid():
    avoid = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0)]
    colors = distinct_colors(10, avoid=avoid)
    assert len(colors) == 10
    for color in colors:
        assert min(math.dist(color, a) for a in avoid) > 0.15
    assert colors != distinct_colors(10)


def test_distinct_colors_many():
    colors = distinct_colors(600)
    assert len(set(colors)) == 600


def test_resolve_accepts_segment_objects():
    from label_volumes.convert.labelfield import Segment

    segments = {1: Segment("Liver", (1.0, 0.0, 0.0)), 2: Segment("Spleen")}
    structures, _ = resolve_structures(np.array([0, 1, 2], dtype=np.uint16), None, segments)
    assert structures[1] == ("Liver", (1.0, 0.0, 0.0))
    assert structures[2][0] == "Spleen"


def test_distinct_colors_for_a_cell_segmentation():
    """10,000 colours (a label per cell): all different, valid, and prefix-stable past 512."""
    colors = distinct_colors(10_000)
    assert len(set(colors)) == 10_000
    assert all(0.0 <= c <= 1.0 for color in colors for c in color)
    assert distinct_colors(512) == colors[:512]
    assert distinct_colors(700) == colors[:700]
    # the sequence part keeps away from black and white like the sampled part
    assert min(max(c) for c in colors[512:]) > 0.2 and max(min(c) for c in colors[512:]) < 0.9

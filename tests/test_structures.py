"""resolve_structures (labels of a volume to names and colours, from a colour table, the
image's own segments or generated) and safe_name (structure names as file names)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from label_volumes.convert.tables.read import ColorTable, read_color_table
from label_volumes.convert.tables.structures import resolve_structures, safe_name

# --------------------------------------------------------------------------------------------
# resolve_structures


@pytest.fixture
def table(tmp_path) -> ColorTable:
    text = "0,background,0,0,0\n" + "".join(
        f"{i},structure_{i},{i * 20},{255 - i * 20},{(i * 37) % 256}\n" for i in range(1, 11)
    )
    path = tmp_path / "table.csv"
    path.write_text(text, encoding="utf-8")
    return read_color_table(path)


def test_resolve_all_in_table(table):
    structures, warnings = resolve_structures(np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]), table)
    assert list(structures) == list(range(1, 11))
    assert structures[3] == ("structure_3", (60 / 255, 195 / 255, 111 / 255))  # the table's row 3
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
    assert structures[1] == ("structure_1", (20 / 255, 235 / 255, 37 / 255))  # the table's row 1
    assert structures[50] == ("Kidney", (0.2, 0.3, 0.4))


def test_resolve_is_deterministic(table):
    assert resolve_structures([1, 77, 78], table) == resolve_structures([78, 1, 77], table)


def test_resolve_accepts_segment_objects():
    from label_volumes.convert.labelfield import Segment

    segments = {1: Segment("Liver", (1.0, 0.0, 0.0)), 2: Segment("Spleen")}
    structures, _ = resolve_structures(np.array([0, 1, 2], dtype=np.uint16), None, segments)
    assert structures[1] == ("Liver", (1.0, 0.0, 0.0))
    assert structures[2][0] == "Spleen"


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

"""Neurons in the atlas (issue 20): SWC files read and checked, split into unbranched tubes of
one compartment type, coloured per neuron or per type, and a straight segment rendered as a
tube along VTK's projection of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.plan.jobs import RenderJob
from label_volumes.addon.plan.userdata.job import legend_entries
from label_volumes.addon.plan.userdata.neurons import TYPE_COLORS, neuron_parts, polylines
from label_volumes.addon.plan.userdata.palette import palette8
from label_volumes.addon.plan.userdata.swc import read_swc
from label_volumes.addon.plan.vtk_camera import project_vtk
from label_volumes.convert.errors import InputError

from helpers import COLORS, SAMPLE, run

try:  # tests/ is on sys.path (no __init__.py): pytest's default import mode
    from test_points import CAMERA, SIZE, coverage, render_points, write
except ImportError:  # pragma: no cover - if tests/ ever becomes a package
    from tests.test_points import CAMERA, SIZE, coverage, render_points, write

#: A soma (one sample, radius 5), a dendrite of three samples that branches in two, an axon.
NEURON = """# id type x y z radius parent
1 1 0 0 0 5 -1
2 3 10 0 0 1 1
3 3 20 0 0 1 2   # inline comments are fine
4 3 30 0 0 1 3
5 3 30 10 0 0.8 4
6 3 30 20 0 0.6 5
7 2 30 -10 0 0.5 4
"""


def test_swc_reads_with_scale_and_splits_into_runs_of_one_type(tmp_path):
    path = write(tmp_path / "cell.swc", NEURON)
    neuron = read_swc(path, 0.001)
    assert len(neuron) == 7 and neuron.name == "cell"
    np.testing.assert_allclose(neuron.xyz[2], [0.02, 0, 0])
    assert neuron.radius[0] == pytest.approx(0.005)
    assert neuron.parent.tolist() == [-1, 0, 1, 2, 3, 4, 3]
    assert [r.tolist() for r in polylines(neuron)] == [[0, 1, 2, 3], [3, 4, 5], [3, 6]]
    (part,) = neuron_parts([path], 1.0)
    assert part.color == palette8(1)[0] and part.kind == "neuron"
    assert part.tubes[0].radius.tolist() == [1, 1, 1, 1]  # leaving the soma: not a cone
    np.testing.assert_array_equal(part.spheres, [[0, 0, 0, 5]])  # the one-sample soma
    by_type = {p.label: p for p in neuron_parts([path], 1.0, "type")}
    assert list(by_type) == ["soma", "axon", "basal dendrite"]
    assert by_type["axon"].color == TYPE_COLORS[2] and len(by_type["axon"].tubes) == 1
    assert by_type["soma"].name == "cell soma" and not by_type["soma"].tubes


def test_neuron_colours_follow_the_point_groups_in_the_legend(tmp_path):
    cells = write(tmp_path / "cells.csv", "x,y,z,group\n0,0,0,a\n0,0,1,b\n")
    one, two = write(tmp_path / "one.swc", NEURON), write(tmp_path / "two.swc", NEURON)
    job = RenderJob(source=Path(SAMPLE), output=Path("x.png"), points=[cells],
                    neurons=[one, two])  # fmt: skip
    entries = legend_entries(job)
    assert [(e.name, e.kind) for e in entries] == [
        ("a", "points"), ("b", "points"), ("one", "neuron"), ("two", "neuron")
    ]  # fmt: skip
    assert [e.color for e in entries] == palette8(4)
    job.neuron_color = "type"
    assert [(e.name, e.hex) for e in legend_entries(job)[2:]] == [
        ("soma", "#808080"), ("axon", "#d62728"), ("basal dendrite", "#1f77b4")
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "neuron file not found: {path}"),
        (
            "1 1 0 0 0 1 -1\n2 3 1 0 0 1 9\n",
            "cell.swc line 2: parent 9 of sample 2 is not in the file",
        ),
        (
            "1 1 0 0 0 1 -1\n2 3 1 0\n",
            r"cell.swc line 2: 4 values, a sample needs 7 \(id type x "
            r"y z radius parent\)",
        ),
        ("1 1 0 0 zero 1 -1\n", "cell.swc line 1: 'zero' is not a number"),
        (
            "1 1 0 0 0 1 -1\n1 3 1 0 0 1 1\n",
            "cell.swc line 2: sample id 1 appears twice "
            r"\(first on line 1\)",
        ),
        ("1 3 0 0 0 1 2\n2 3 1 0 0 1 1\n", "cell.swc line 1: sample 1 is in a loop of parents"),
        ("1 1 0 0 0 -2 -1\n", "cell.swc line 1: radius -2 is negative"),
        ("# nothing\n", "cell.swc: no samples"),
    ],
)
def test_bad_swc_files_are_one_line(tmp_path, text, message):
    path = tmp_path / "cell.swc"
    if text is not None:
        write(path, text)
    with pytest.raises(InputError, match="^" + message.format(path=path)) as caught:
        read_swc(path)
    assert "\n" not in str(caught.value)


def test_bad_neuron_input_exits_with_one_line(tmp_path, capsys):
    bad = write(tmp_path / "cell.swc", "1 1 0 0 0 1 -1\n2 3 1 0 0 1 7\n")
    out = str(tmp_path / "x.png")
    code, _, err = run(capsys, "render", SAMPLE, "--colors", COLORS, "-o", out, "--neurons",
                       str(bad))  # fmt: skip
    assert (code, err.strip().splitlines()) == (
        1, ["label-volumes: error: cell.swc line 2: parent 7 of sample 2 is not in the file"]
    )  # fmt: skip
    for option, value in (("--neuron-scale", "0"), ("--neuron-color", "axon")):
        code, _, err = run(capsys, "render", SAMPLE, "-o", out, "--neurons", str(bad),
                           option, value)  # fmt: skip
        assert code == 2 and len(err.strip().splitlines()) == 1, err
    code, _, err = run(capsys, "render", SAMPLE, "-o", out, "--neuron-scale", "0.001")
    assert code == 2 and "--neuron-scale needs --neurons FILE.swc" in err


@pytest.mark.render
def test_a_straight_segment_renders_as_a_tube_along_its_projection(blender, tmp_path, capsys):
    """Two samples 36 mm apart (written in um, scaled to mm), radius 1.5 mm: the tube's pixels
    lie along the projected segment, from one projected end to the other."""
    a, b = np.array([-30.0, 3.0, 40.0]), np.array([0.0, 3.0, 60.0])
    swc = write(tmp_path / "axon.swc", "# straight\n1 2 {} {} {} 1500 -1\n2 2 {} {} {} 1500 1\n"
                .format(*(1000 * a), *(1000 * b)))  # fmt: skip
    image = render_points(capsys, tmp_path / "n.png", "--neurons", str(swc), "--neuron-scale",
                          "0.001")  # fmt: skip
    (entry,) = legend_entries(RenderJob(source=Path(SAMPLE), output=Path("x.png"),
                                        neurons=[swc], neuron_scale=0.001))  # fmt: skip
    weight = coverage(image, entry.color)
    pa, pb = project_vtk(np.stack([a, b]), CAMERA, SIZE, SIZE)
    ys, xs = np.nonzero(weight > 0.5)
    pixels = np.stack([xs, ys], axis=1) + 0.5
    along = pb - pa
    length = np.linalg.norm(along)
    unit = along / length
    t = (pixels - pa) @ unit
    off = np.abs((pixels - pa) @ np.array([-unit[1], unit[0]]))
    assert len(pixels) > length  # a tube at least a pixel wide all along
    assert off.max() < 2.5  # radius 1.5 mm is about 1 px here: no pixel strays from the line
    assert t.min() < 2.0 and t.max() > length - 2.0  # from one end to the other
    w = weight[ys, xs]  # the weighted principal axis is the projected segment's direction
    centred = pixels - np.average(pixels, axis=0, weights=w)
    _, _, vt = np.linalg.svd(centred * np.sqrt(w)[:, None], full_matrices=False)
    assert abs(vt[0] @ unit) > np.cos(np.radians(3.0))

"""``--turntable-axis``: a turntable about the view up (as before) or an axis of the subject.

From ``--view superior`` the view up is anterior, so the default turntable turns about the
front-to-back axis; ``superior-inferior`` turns about the vertical, and from above the picture
then spins in place (frame 180 degrees on is the first frame rotated by half a turn).
"""

from __future__ import annotations

import numpy as np
import pytest

from label_volumes.addon.plan.frames import batch_frames
from label_volumes.addon.plan.values import job_from_values
from label_volumes.addon.plan.views import standard_view, turntable_axis
from label_volumes.addon.plan.vtk_camera import orbit_camera
from label_volumes.convert.errors import ArgumentError

from helpers import COLORS, SAMPLE, read_rgb_levels, run

BOX = ((-10.0, -20.0, -5.0), (10.0, 20.0, 5.0))


def test_about_the_vertical_from_above_the_camera_stays_and_the_picture_spins():
    cam = standard_view("superior", *BOX, "RAS")
    turned = orbit_camera(cam, 90.0, turntable_axis("superior-inferior", "RAS"))
    assert turned.position == pytest.approx(cam.position)
    assert turned.focal_point == pytest.approx(cam.focal_point)
    assert cam.view_up == pytest.approx((0.0, 1.0, 0.0))  # anterior up
    assert turned.view_up == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)  # counter-clockwise


def test_the_default_axis_is_the_view_up_as_before():
    cam = standard_view("superior", *BOX, "RAS")
    turned = orbit_camera(cam, 90.0, turntable_axis("view-up", "RAS"))
    assert turned.view_up == cam.view_up
    d = np.subtract(cam.position, cam.focal_point)
    t = np.subtract(turned.position, turned.focal_point)
    assert np.linalg.norm(t) == pytest.approx(np.linalg.norm(d))
    assert t[2] == pytest.approx(0.0, abs=1e-9)  # from above to the side: about front-to-back
    assert t[0] == pytest.approx(np.linalg.norm(d))


def test_from_the_front_about_the_vertical_the_camera_goes_round_the_subject():
    cam = standard_view("anterior", *BOX, "RAS")
    turned = orbit_camera(cam, 90.0, turntable_axis("superior-inferior", "RAS"))
    t = np.subtract(turned.position, turned.focal_point)
    assert t / np.linalg.norm(t) == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)  # to the left
    assert turned.view_up == pytest.approx((0.0, 0.0, 1.0))


def test_axes_are_anatomical_in_each_space():
    assert turntable_axis("left-right", "RAS") == (1.0, 0.0, 0.0)
    assert turntable_axis("left-right", "LPS") == (-1.0, 0.0, 0.0)
    assert turntable_axis("anterior-posterior", "LPS") == (0.0, -1.0, 0.0)
    assert turntable_axis("superior-inferior", "unknown") == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="unknown turntable axis 'up'"):
        turntable_axis("up")


def test_jobs_take_the_axis_and_refuse_it_without_a_turntable(tmp_path):
    values = {"source": SAMPLE, "colors": COLORS, "output": "t.png", "turntable": 4}
    job = job_from_values({**values, "turntable_axis": "superior-inferior"}, tmp_path, "test")
    assert job.turntable_axis == "superior-inferior"
    assert [f.job.turntable_axis for f in batch_frames([job])] == ["superior-inferior"] * 4
    with pytest.raises(ArgumentError, match="turntable_axis must be one of"):
        job_from_values({**values, "turntable_axis": "vertical"}, tmp_path, "test")
    lone = {**values, "turntable": 0, "turntable_axis": "left-right"}
    with pytest.raises(ArgumentError, match="--turntable-axis needs --turntable N"):
        job_from_values(lone, tmp_path, "test")


def test_the_command_line_refuses_an_unknown_axis(capsys, tmp_path):
    out = str(tmp_path / "t.png")
    code, _, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o", out,
                       "--turntable", "2", "--turntable-axis", "up")  # fmt: skip
    assert code == 2
    assert "invalid choice: 'up'" in err and "superior-inferior" in err


@pytest.mark.render
def test_a_turntable_from_above_about_the_vertical_spins_the_picture(capsys, tmp_path):
    """Two frames (0 and 180 degrees) of the sample from above, 64 px: about the vertical the
    second is the first turned by half a turn; about the view up (the default) it is not."""
    pictures = {}
    for axis in ("superior-inferior", "view-up"):
        out = tmp_path / axis / "t_{frame}.png"
        code, _, err = run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o",
                           str(out), "--size", "64", "64", "--preset", "draft", "--view",
                           "superior", "--turntable", "2", "--turntable-axis", axis)  # fmt: skip
        assert code == 0, err
        pictures[axis] = [read_rgb_levels(out.parent / f"t_{n}.png") for n in (0, 1)]
    first, half = pictures["superior-inferior"]
    assert (first.min(-1) < 250).sum() > 400  # the sample shows
    spun = np.abs(np.rot90(first, 2) - half).mean()
    assert spun < 2.0
    default_first, default_half = pictures["view-up"]
    assert np.abs(default_first - first).mean() < 1.0  # frame 0 is the same view either way
    assert np.abs(np.rot90(default_first, 2) - default_half).mean() > 5 * max(spun, 0.5)

"""Progress inside one long render: Cycles' samples (and the time left) reach the terminal."""

from __future__ import annotations

import pytest

from label_volumes.addon.render.still import parse_render_stats, render_still


@pytest.mark.parametrize(
    ("stats", "expected"),
    [
        ("Remaining: 00:03.12 | Mem: 3M | Sample 4/16", (4, 16, "00:03.12 left")),
        ("Mem: 2M | Sample 0/16", (0, 16, "")),
        ("Fra:1 Mem:12.3M | Time:00:01.20 | Remaining:00:00.40 | Sample 9/64", (9, 64, "")),
        ("Mem: 0M | Synchronizing object | Cube", None),
        ("Time: 00:01.61 (Saving: 00:00.19)", None),
    ],
)
def test_cycles_status_lines_parse_into_samples_and_time_left(stats, expected):
    assert parse_render_stats(stats) == expected


@pytest.mark.render
def test_a_render_tells_its_samples_as_they_are_taken(blender, tmp_path):
    """A real Cycles render reports every sample up to the last, in order."""
    from label_volumes.addon.plan.vtk_camera import VtkCamera
    from label_volumes.addon.scene.camera import set_vtk_camera

    scene = blender.data.scenes[0]
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 6
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = 32
    cam = VtkCamera((0.0, -10.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    set_vtk_camera(scene, cam, blender.data.objects.new("root", None).matrix_world)
    calls: list[tuple[int, int, str]] = []
    render_still(scene, tmp_path / "p.png", progress=lambda d, t, w: calls.append((d, t, w)))
    done = [d for d, _, _ in calls]
    assert calls and {t for _, t, _ in calls} == {6}
    assert done == sorted(done) and done[-1] == 6
    assert (tmp_path / "p.png").is_file()
    assert not [h for h in blender.app.handlers.render_stats if "on_stats" in repr(h)]

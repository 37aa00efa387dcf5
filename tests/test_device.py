"""``--device cpu|gpu|auto``: where Cycles renders (addon/render/device.py).

This machine has no GPU: ``cpu`` and ``auto`` render on the CPU (``auto`` says so), ``gpu``
stops in one line naming the backends looked for (exit code 1). Where a GPU is present, the
GPU branch is tested instead (and the no-GPU tests skip with the reason).
"""

from __future__ import annotations

import pytest

from label_volumes.addon.plan.values import job_from_values
from label_volumes.convert.errors import ArgumentError

from helpers import COLORS, SAMPLE, read_rgb_levels, run

pytestmark = pytest.mark.render

LOOKED_FOR = "looked for OptiX, CUDA, HIP, oneAPI, Metal"


@pytest.fixture(scope="module")
def gpu():
    """The GPU Cycles finds here, or None."""
    bpy = pytest.importorskip("bpy")
    from label_volumes.addon.render.device import find_gpu

    found = find_gpu()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return found


def render(capsys, tmp_path, *args: str) -> tuple[int, str, str]:
    out = tmp_path / "d.png"
    return run(capsys, "render", str(SAMPLE), "--colors", str(COLORS), "-o", str(out),
               "--size", "32", "32", "--preset", "draft", *args)  # fmt: skip


def test_cpu_renders_on_the_cpu_and_says_nothing_of_it(capsys, tmp_path, gpu):
    import bpy

    code, _, err = render(capsys, tmp_path, "--device", "cpu")
    assert code == 0, err
    assert bpy.data.scenes[0].cycles.device == "CPU"
    assert "device:" not in err
    assert (read_rgb_levels(tmp_path / "d.png").min(-1) < 250).sum() > 50  # the sample shows


def test_auto_takes_the_cpu_without_a_gpu_and_says_so(capsys, tmp_path, gpu):
    import bpy

    if gpu is not None:
        pytest.skip(f"a GPU is present ({gpu.line()}): auto takes it")
    code, _, err = render(capsys, tmp_path, "--device", "auto")
    assert code == 0, err
    assert bpy.data.scenes[0].cycles.device == "CPU"
    assert f"device: CPU (no GPU found: {LOOKED_FOR})" in err.splitlines()


def test_gpu_without_one_stops_in_one_line(capsys, tmp_path, gpu):
    if gpu is not None:
        pytest.skip(f"a GPU is present ({gpu.line()})")
    code, _, err = render(capsys, tmp_path, "--device", "gpu")
    assert code == 1
    assert err.strip().splitlines()[-1] == (
        f"label-volumes: error: --device gpu: no GPU found ({LOOKED_FOR}); use --device cpu or auto"
    )
    assert not (tmp_path / "d.png").exists()


def test_gpu_renders_on_the_gpu_where_there_is_one(capsys, tmp_path, gpu):
    import bpy

    if gpu is None:
        pytest.skip(f"no GPU on this machine ({LOOKED_FOR})")
    code, _, err = render(capsys, tmp_path, "--device", "gpu")
    assert code == 0, err
    assert bpy.data.scenes[0].cycles.device == "GPU"
    prefs = bpy.context.preferences.addons["cycles"].preferences
    assert prefs.compute_device_type == gpu.backend
    assert all(d.use == (d.type == gpu.backend) for d in prefs.devices)
    assert (read_rgb_levels(tmp_path / "d.png").min(-1) < 250).sum() > 50


def test_a_device_of_another_name_is_refused(tmp_path):
    values = {"source": SAMPLE, "colors": COLORS, "output": "d.png"}
    assert job_from_values({**values, "device": "auto"}, tmp_path, "test").device == "auto"
    assert job_from_values(values, tmp_path, "test").device == "cpu"
    with pytest.raises(ArgumentError, match="device must be one of cpu, gpu, auto, got 'tpu'"):
        job_from_values({**values, "device": "tpu"}, tmp_path, "test")


def test_the_panel_device_reaches_the_render_settings(blender):
    import label_volumes
    from label_volumes.addon.render.job_scene import panel_render_settings
    from label_volumes.addon.render.settings import configure_render

    label_volumes.register()
    try:
        scene = blender.data.scenes[0]
        assert panel_render_settings(scene, None).device == "cpu"
        scene.label_volumes.render_device = "auto"
        settings = panel_render_settings(scene, None)
        assert settings.device == "auto"
        configure_render(scene, settings, apply_preset=False)  # another device: set anyway
        assert scene["lv_device"].startswith("device: ")
    finally:
        label_volumes.unregister()

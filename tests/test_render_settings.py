"""Render settings: preset values, world colour and film on real renders, safe still writing."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon import render_settings as rs
from label_volumes.addon.camera import VtkCamera, set_vtk_camera
from label_volumes.addon.render_settings import (
    PRESETS,
    RenderError,
    configure_render,
    render_still,
)
from label_volumes.convert.colors import srgb_to_linear

CAM = VtkCamera(position=(0.0, -100.0, 0.0), focal_point=(0.0, 0.0, 0.0), view_up=(0, 0, 1))


def _read_png(path: Path) -> np.ndarray:
    """(h, w, c) uint8, top row first, read by VTK (independently of Blender)."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    img = reader.GetOutput()
    w, h, _ = img.GetDimensions()
    arr = vtk_to_numpy(img.GetPointData().GetScalars())
    return arr.reshape(h, w, -1)[::-1]


def _scene_with_camera(bpy):
    from mathutils import Matrix

    scene = bpy.data.scenes[0]
    set_vtk_camera(scene, CAM, Matrix.Scale(0.001, 4), scene_radius_m=0.05)
    return scene


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_preset_values_are_applied(blender, preset: str) -> None:
    scene = blender.data.scenes[0]
    p = configure_render(scene, preset=preset, size=(64, 48), background=(1, 1, 1))
    assert p == PRESETS[preset]
    r, cy, view = scene.render, scene.cycles, scene.view_settings
    assert r.engine == "CYCLES" and cy.device == "CPU"
    assert (r.resolution_x, r.resolution_y, r.resolution_percentage) == (64, 48, 100)
    assert cy.samples == p.samples
    assert cy.volume_biased is True
    assert math.isclose(cy.volume_step_rate, p.volume_step_rate, rel_tol=1e-6)
    assert cy.volume_max_steps == p.volume_max_steps
    assert cy.use_denoising == (p.use_denoising and rs.denoising_available())
    assert cy.pixel_filter_type == p.pixel_filter_type
    assert math.isclose(cy.filter_width, p.filter_width, rel_tol=1e-6)
    assert cy.volume_bounces == 0 and cy.max_bounces == 0  # emission-absorption
    assert (view.view_transform, view.look) == ("Standard", "None")
    assert view.exposure == 0.0 and view.gamma == 1.0
    assert r.film_transparent is False
    img = r.image_settings
    assert (img.file_format, img.color_mode, img.color_depth) == ("PNG", "RGB", "8")


def test_presets_are_ordered_draft_faster_final_cleaner() -> None:
    draft, final = PRESETS["draft"], PRESETS["final"]
    # emission-absorption ray marching is nearly noise-free at 1 spp: final spends its time on
    # a finer step and the denoiser (benchmarks/results/render.md), draft on neither
    assert draft.volume_step_rate > final.volume_step_rate
    assert final.use_denoising and not draft.use_denoising
    assert draft.samples <= final.samples and draft.lit_samples < final.lit_samples


def test_overrides_and_options(blender) -> None:
    scene = blender.data.scenes[0]
    configure_render(scene, preset="final", samples=3, threads=1, transparent=True, lit=True)
    assert scene.cycles.samples == 3
    assert scene.render.threads_mode == "FIXED" and scene.render.threads == 1
    assert scene.render.film_transparent is True
    assert scene.render.image_settings.color_mode == "RGBA"
    assert scene.cycles.volume_bounces > 0
    configure_render(scene, preset="draft", denoise=True)
    assert scene.cycles.use_denoising == rs.denoising_available()
    assert scene.render.threads_mode == "AUTO"
    with pytest.raises(ValueError, match="preset"):
        configure_render(scene, preset="ultra")
    with pytest.raises(ValueError):
        configure_render(scene, size=(0, 10))
    with pytest.raises(ValueError):
        configure_render(scene, samples=0)


def test_world_colour_is_scene_linear(blender) -> None:
    scene = blender.data.scenes[0]
    configure_render(scene, background=(0.2, 0.5, 0.8))
    tree = scene.world.node_tree
    bg = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    out = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    assert out.inputs["Surface"].links[0].from_node == bg
    np.testing.assert_allclose(
        bg.inputs["Color"].default_value[:3], srgb_to_linear((0.2, 0.5, 0.8)), atol=1e-6
    )
    assert bg.inputs["Strength"].default_value == 1.0
    # Background None leaves the world alone.
    configure_render(scene, background=None)
    np.testing.assert_allclose(
        bg.inputs["Color"].default_value[:3], srgb_to_linear((0.2, 0.5, 0.8)), atol=1e-6
    )


def test_denoiser_is_in_this_build() -> None:
    pytest.importorskip("bpy")
    assert rs.denoising_available()


@pytest.mark.render
@pytest.mark.parametrize("colour", [(1.0, 1.0, 1.0), (0.2, 0.5, 0.8), (0.9, 0.1, 0.35)])
def test_background_pixels_are_the_display_colour(blender, tmp_path: Path, colour) -> None:
    scene = _scene_with_camera(blender)
    configure_render(scene, preset="draft", size=(32, 32), samples=1, background=colour)
    out = render_still(scene, tmp_path / "bg.png")
    px = _read_png(out)
    assert px.shape == (32, 32, 3)
    want = np.round(np.asarray(colour) * 255)
    assert np.abs(px.reshape(-1, 3).astype(float) - want).max() <= 2


@pytest.mark.render
def test_transparent_film_gives_alpha_zero(blender, tmp_path: Path) -> None:
    scene = _scene_with_camera(blender)
    configure_render(scene, preset="draft", size=(32, 32), samples=1, transparent=True)
    px = _read_png(render_still(scene, tmp_path / "alpha.png"))
    assert px.shape == (32, 32, 4)
    assert (px[..., 3] == 0).all()


@pytest.mark.render
def test_render_still_replaces_an_old_file_and_leaves_no_temporary(blender, tmp_path: Path):
    scene = _scene_with_camera(blender)
    configure_render(scene, preset="draft", size=(16, 16), samples=1)
    dest = tmp_path / "still.png"
    dest.write_bytes(b"old")
    assert render_still(scene, dest) == dest.resolve()
    assert dest.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["still.png"]
    assert scene.render.filepath == "/tmp/"  # restored (factory default)


def test_render_still_refuses_missing_or_bad_folders(blender, tmp_path: Path) -> None:
    scene = _scene_with_camera(blender)
    with pytest.raises(RenderError, match="does not exist"):
        render_still(scene, tmp_path / "missing" / "x.png")
    (tmp_path / "afile").write_text("")
    with pytest.raises(RenderError):
        render_still(scene, tmp_path / "afile" / "x.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root can write anywhere")
def test_render_still_refuses_an_unwritable_folder(blender, tmp_path: Path) -> None:
    scene = _scene_with_camera(blender)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(RenderError, match="not writable"):
            render_still(scene, ro / "x.png")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_render_still_refuses_a_scene_without_camera(blender, tmp_path: Path) -> None:
    scene = blender.data.scenes[0]
    with pytest.raises(RenderError, match="camera"):
        render_still(scene, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("failure", ["raises", "writes_nothing"])
def test_a_failed_render_leaves_nothing_behind(blender, tmp_path: Path, monkeypatch, failure):
    """A render that dies half-way (or writes nothing) leaves no file and keeps the old one."""
    scene = _scene_with_camera(blender)
    dest = tmp_path / "still.png"
    dest.write_bytes(b"previous image")

    def broken(sc):
        if failure == "writes_nothing":
            return {"FINISHED"}
        Path(sc.render.filepath).write_bytes(b"\x89PNG half")
        raise RuntimeError("Error: out of memory")

    monkeypatch.setattr(rs, "_render_operator", broken)
    with pytest.raises(RenderError):
        render_still(scene, dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["still.png"]
    assert dest.read_bytes() == b"previous image"


def test_lit_shading_takes_more_samples_and_denoises(blender) -> None:
    scene = blender.data.scenes[0]
    applied = configure_render(scene, preset="draft", lit=True)
    assert scene.cycles.samples == PRESETS["draft"].lit_samples == applied.samples > 1
    assert scene.cycles.use_denoising == rs.denoising_available()
    assert scene.cycles.volume_bounces > 0
    configure_render(scene, preset="draft", lit=False)
    assert scene.cycles.samples == PRESETS["draft"].samples and not scene.cycles.use_denoising

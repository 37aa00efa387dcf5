"""Render settings: preset values, world colour and film on real renders, safe still writing."""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.plan import looks
from label_volumes.addon.plan.jobs import RenderSettings
from label_volumes.addon.plan.presets import DEFAULT_PRESET, PRESET_NAMES, preset_items
from label_volumes.addon.plan.vtk_camera import VtkCamera
from label_volumes.addon.render import settings as rs
from label_volumes.addon.render import still
from label_volumes.addon.render.settings import (
    PRESETS,
    RenderError,
    configure_render,
    preset_pending,
)
from label_volumes.addon.render.still import render_still
from label_volumes.addon.scene.camera import set_vtk_camera
from label_volumes.convert.colors import srgb_to_linear
from label_volumes.convert.errors import ArgumentError

from helpers import read_png, sky_world

CAM = VtkCamera(position=(0.0, -100.0, 0.0), focal_point=(0.0, 0.0, 0.0), view_up=(0, 0, 1))


def cfg(scene, *, apply_preset: bool = True, keep_world: bool = False, **settings):
    """configure_render with RenderSettings(**settings)."""
    return configure_render(
        scene, RenderSettings(**settings), apply_preset=apply_preset, keep_world=keep_world
    )


def _scene_with_camera(bpy):
    from mathutils import Matrix

    scene = bpy.data.scenes[0]
    set_vtk_camera(scene, CAM, Matrix.Scale(0.001, 4), scene_radius_m=0.05)
    return scene


def cycles_offers_oidn(bpy) -> bool:
    """Whether Cycles itself offers OpenImageDenoise: a scene's denoiser choice (an enum Cycles
    fills with the denoisers its build has) takes it. Asked of Cycles, not of
    settings.denoising_available(), the function under test."""
    scene = bpy.data.scenes.new("denoiser probe")
    try:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    except TypeError as exc:  # enum "OPENIMAGEDENOISE" not found in (...)
        assert "not found" in str(exc), exc
        return False
    else:
        return scene.cycles.denoiser == "OPENIMAGEDENOISE"
    finally:
        bpy.data.scenes.remove(scene)


@pytest.fixture
def oidn(blender) -> bool:
    """Whether this Cycles has OpenImageDenoise (see cycles_offers_oidn)."""
    return cycles_offers_oidn(blender)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_preset_values_are_applied(blender, oidn, preset: str) -> None:
    scene = blender.data.scenes[0]
    p = cfg(scene, preset=preset, size=(64, 48), background=(1, 1, 1))
    assert p == PRESETS[preset]
    r, cy, view = scene.render, scene.cycles, scene.view_settings
    assert r.engine == "CYCLES" and cy.device == "CPU"
    assert (r.resolution_x, r.resolution_y, r.resolution_percentage) == (64, 48, 100)
    assert cy.samples == p.samples
    assert cy.volume_biased is True
    assert math.isclose(cy.volume_step_rate, p.volume_step_rate, rel_tol=1e-6)
    assert cy.volume_max_steps == p.volume_max_steps
    assert cy.use_denoising == (p.use_denoising and oidn)
    assert cy.pixel_filter_type == p.pixel_filter_type
    assert math.isclose(cy.filter_width, p.filter_width, rel_tol=1e-6)
    assert cy.volume_bounces == 0 and cy.max_bounces == 0  # emission-absorption
    assert (view.view_transform, view.look) == ("Standard", "None")
    assert view.exposure == 0.0 and view.gamma == 1.0
    assert r.film_transparent is False
    img = r.image_settings
    assert (img.file_format, img.color_mode, img.color_depth) == ("PNG", "RGB", "8")


def test_presets_are_the_measured_rows() -> None:
    draft, final = PRESETS["draft"], PRESETS["final"]
    # emission-absorption ray marching is nearly noise-free at 1 spp: final spends its time on
    # a finer step and the denoiser (benchmarks/results/render.md), draft on neither
    assert (draft.samples, draft.volume_step_rate, draft.use_denoising) == (1, 4.0, False)
    assert (final.samples, final.volume_step_rate, final.use_denoising) == (1, 2.0, True)
    assert (draft.lit_samples, final.lit_samples) == (2, 8)


def test_preset_texts_choices_and_defaults_come_from_one_table(blender) -> None:
    """The panel's tooltips said "4 samples"/"16 samples" for presets of 1 sample, and the
    default preset was draft in two places and final in a third."""
    import argparse

    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.properties import groups as properties
    from label_volumes.addon.render.cli import add_render_parser

    assert dict((n, t) for n, _, t in preset_items()) == {
        "draft": "1 sample, ray-march step rate 4, no denoising; lit-traced shading: 2 samples, "
        "denoised: quick previews",
        "final": "1 sample, ray-march step rate 2, denoised; lit-traced shading: 8 samples, "
        "denoised: finished pictures",
    }
    assert preset_items() == properties.PRESET_ITEMS
    panel = properties.LabelVolumesSceneSettings.__annotations__["render_preset"].keywords
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    add_render_parser(sub)
    cli = parser.parse_args(["render", "x", "-o", "x.png"])
    action = next(a for a in sub.choices["render"]._actions if a.dest == "preset")
    assert tuple(action.choices) == PRESET_NAMES == ("draft", "final")
    assert cli.preset is None  # the job's default applies
    defaults = {panel["default"], RenderJob(source=Path("x"), output=Path("x.png")).preset,
                RenderSettings().preset}  # fmt: skip
    assert defaults == {DEFAULT_PRESET} == {"final"}


def test_defaults_come_from_their_one_definition() -> None:
    import argparse

    from label_volumes.addon.plan.jobs import RenderJob
    from label_volumes.addon.plan.presets import DEFAULT_BACKGROUND, DEFAULT_SIZE
    from label_volumes.addon.plan.vtk_camera import DEFAULT_VIEW_ANGLE_DEG
    from label_volumes.addon.properties import groups as properties
    from label_volumes.addon.render.cli import add_render_parser
    from label_volumes.addon.ui.operators import edit as operators_edit

    def default(cls, name):
        return cls.__annotations__[name].keywords["default"]

    job = RenderJob(source=Path("x"), output=Path("x.png"))
    scene = properties.LabelVolumesSceneSettings
    atlas = properties.LabelVolumesAtlasSettings
    op = operators_edit.LABEL_VOLUMES_OT_apply_opacity_selected
    assert job.size == RenderSettings().size == tuple(default(scene, "render_size"))
    assert job.size == DEFAULT_SIZE == (800, 800)
    assert job.background == RenderSettings().background == tuple(default(scene, "background"))
    assert job.background == DEFAULT_BACKGROUND == (1.0, 1.0, 1.0)
    assert job.opacity == default(atlas, "opacity") == default(atlas, "selection_opacity")
    assert job.opacity == default(op, "opacity") == looks.DEFAULT_ALPHA == 0.25
    assert job.unit_distance is None  # the atlas's own (its voxel), see test_unit_distance.py
    assert default(atlas, "unit_distance") == looks.DEFAULT_UNIT_DISTANCE_MM == 1.0
    assert job.camera_view_angle == VtkCamera((0, 0, 1), (0, 0, 0), (0, 1, 0)).view_angle_deg
    assert job.camera_view_angle == DEFAULT_VIEW_ANGLE_DEG == 30.0
    sub = argparse.ArgumentParser().add_subparsers()
    add_render_parser(sub)
    helps = {a.dest: a.help for a in sub.choices["render"]._actions}
    assert [helps[k] for k in ("size", "opacity", "camera_view_angle")] == [
        "pixels (800 800)", "opacity per unit distance (default 0.25)", "vertical (30)",
    ]  # fmt: skip


def test_overrides_and_options(blender, oidn) -> None:
    scene = blender.data.scenes[0]
    cfg(scene, preset="final", samples=3, threads=1, transparent=True, shading="lit-traced")
    assert scene.cycles.samples == 3
    assert scene.render.threads_mode == "FIXED" and scene.render.threads == 1
    assert scene.render.film_transparent is True
    assert scene.render.image_settings.color_mode == "RGBA"
    assert scene.cycles.volume_bounces > 0
    cfg(scene, preset="draft", denoise=True)
    assert scene.cycles.use_denoising == oidn
    assert scene.render.threads_mode == "AUTO"


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"preset": "ultra"}, "unknown render preset 'ultra'; expected one of draft, final"),
        ({"size": (0, 10)}, "render size must be two whole numbers 1..16384, got (0, 10)"),
        ({"samples": 0}, "samples must be a whole number >= 1, got 0"),
        ({"compositing": "vtk"}, "compositing must be one of linear, display, got 'vtk'"),
        ({"background": (2, 0, 0)}, "background takes 3 display values 0..1, got (2, 0, 0)"),
    ],
)
def test_configure_render_checks_everything_before_touching_the_scene(blender, settings, message):
    """A bad value used to raise half-way, after the size and film had been changed."""
    scene = blender.data.scenes[0]
    scene.render.resolution_x, scene.cycles.samples = 123, 77
    with pytest.raises(ArgumentError) as caught:
        cfg(scene, **{"size": (64, 64), **settings})
    assert str(caught.value) == message
    assert (scene.render.resolution_x, scene.cycles.samples, scene.world) == (123, 77, None)
    assert scene.render.engine != "CYCLES"


def test_world_colour_is_scene_linear(blender) -> None:
    scene = blender.data.scenes[0]
    cfg(scene, background=(0.2, 0.5, 0.8))
    tree = scene.world.node_tree
    bg = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    out = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    assert out.inputs["Surface"].links[0].from_node == bg
    np.testing.assert_allclose(
        bg.inputs["Color"].default_value[:3], srgb_to_linear((0.2, 0.5, 0.8)), atol=1e-6
    )
    assert bg.inputs["Strength"].default_value == 1.0
    # Background None leaves the world alone.
    cfg(scene, background=None)
    np.testing.assert_allclose(
        bg.inputs["Color"].default_value[:3], srgb_to_linear((0.2, 0.5, 0.8)), atol=1e-6
    )


def test_denoiser_is_in_this_build(blender) -> None:
    """Blender's own builds for every platform of the manifest (linux-x64, windows-x64,
    macos-arm64), the bpy wheels among them, ship Cycles with OpenImageDenoise."""
    assert cycles_offers_oidn(blender) is True
    assert rs.denoising_available() is True


@pytest.mark.render
@pytest.mark.parametrize("colour", [(1.0, 1.0, 1.0), (0.2, 0.5, 0.8), (0.9, 0.1, 0.35)])
def test_background_pixels_are_the_display_colour(blender, tmp_path: Path, colour) -> None:
    scene = _scene_with_camera(blender)
    cfg(scene, preset="draft", size=(32, 32), samples=1, background=colour)
    out = render_still(scene, tmp_path / "bg.png")
    px = read_png(out)
    assert px.shape == (32, 32, 3)
    want = np.round(np.asarray(colour) * 255)
    assert np.abs(px.reshape(-1, 3).astype(float) - want).max() <= 2


@pytest.mark.render
def test_transparent_film_gives_alpha_zero(blender, tmp_path: Path) -> None:
    scene = _scene_with_camera(blender)
    cfg(scene, preset="draft", size=(32, 32), samples=1, transparent=True)
    px = read_png(render_still(scene, tmp_path / "alpha.png"))
    assert px.shape == (32, 32, 4)
    assert (px[..., 3] == 0).all()


@pytest.mark.render
def test_render_still_replaces_an_old_file_and_leaves_no_temporary(blender, tmp_path: Path):
    scene = _scene_with_camera(blender)
    cfg(scene, preset="draft", size=(16, 16), samples=1)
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
    with pytest.raises(RenderError, match=r"afile/x\.png: \S*afile is a file, not a folder$"):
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
    from label_volumes.convert import errors

    assert RenderError is errors.RenderError and RenderError.exit_code == 1  # the one table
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

    monkeypatch.setattr(still, "_render_operator", broken)
    message = {
        "raises": "rendering .*still.png failed: Error: out of memory$",
        "writes_nothing": r"^Blender wrote no image for .*still.png \(render returned",
    }[failure]
    with pytest.raises(RenderError, match=message):
        render_still(scene, dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["still.png"]
    assert dest.read_bytes() == b"previous image"


def test_traced_lit_shading_takes_more_samples_and_denoises(blender, oidn) -> None:
    scene = blender.data.scenes[0]
    applied = cfg(scene, preset="draft", shading="lit-traced")
    assert scene.cycles.samples == PRESETS["draft"].lit_samples == applied.samples > 1
    assert scene.cycles.use_denoising == oidn
    assert scene.cycles.volume_bounces > 0
    cfg(scene, preset="draft", shading="emission")
    assert scene.cycles.samples == PRESETS["draft"].samples and not scene.cycles.use_denoising
    # fast lit is emission-absorption: emission's samples, no bounces
    cfg(scene, preset="draft", shading="lit")
    assert scene.cycles.samples == PRESETS["draft"].samples and not scene.cycles.use_denoising
    assert scene.cycles.volume_bounces == 0 and scene.cycles.max_bounces == 0


def test_an_unknown_shading_is_refused(blender) -> None:
    with pytest.raises(ArgumentError, match="shading must be one of emission, lit, lit-traced"):
        cfg(blender.data.scenes[0], shading="glossy")


# --- the user's own settings are kept ---------------------------------------------------------


def test_kept_world_and_cycles_settings_stay_the_users(blender) -> None:
    """configure_render used to unlink the sky, reset the strength to 1 and samples to 1."""
    scene = blender.data.scenes[0]
    settings = RenderSettings(preset="draft", size=(40, 30), background=(1.0, 1.0, 1.0))
    assert preset_pending(scene, settings)  # a new scene
    configure_render(scene, settings, apply_preset=True, keep_world=True)
    assert not preset_pending(scene, settings)
    world, bg, sky = sky_world(blender, scene)
    scene.cycles.samples, scene.cycles.volume_step_rate = 64, 0.5
    configure_render(scene, settings, apply_preset=False, keep_world=True)
    assert (scene.cycles.samples, scene.cycles.volume_step_rate) == (64, 0.5)
    assert scene.world == world and bg.inputs["Color"].links[0].from_node == sky
    assert bg.inputs["Strength"].default_value == 3.0
    assert (scene.render.resolution_x, scene.render.resolution_y) == (40, 30)
    # another preset or shading is pending again; an explicit --samples always applies
    assert preset_pending(scene, replace(settings, preset="final"))
    assert preset_pending(scene, replace(settings, shading="lit"))
    assert preset_pending(scene, replace(settings, shading="lit-traced"))
    configure_render(scene, replace(settings, samples=5), apply_preset=False, keep_world=True)
    assert scene.cycles.samples == 5
    # a plain Background is recoloured under keep_world; keep_world=False replaces any world
    configure_render(scene, settings, apply_preset=False, keep_world=False)
    assert not bg.inputs["Color"].is_linked and bg.inputs["Strength"].default_value == 1.0

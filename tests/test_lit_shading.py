"""Fast lit shading (issue 18): the light each voxel receives precomputed into a light grid
(convert/grids/shadow.py), rendered as emission-absorption; lit-traced kept path-traced.

The light grid's physics against closed forms first (no Blender needed), then renders: a
structure in another's shadow is darker than the same structure unshadowed, the light grid
follows clips and lights, lights it cannot stand in for fall back to path tracing, and the
command line renders ``--shading lit`` and reuses the grid.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from test_materials import Scene

from label_volumes.addon.plan.jobs import RenderSettings
from label_volumes.addon.plan.presets import PRESETS
from label_volumes.addon.scene import volume_material as materials
from label_volumes.addon.scene.combined import volume as combined
from label_volumes.convert.grids import shadow, transmittance
from label_volumes.convert.grids.combine import Part, combine_grids

import helpers
from helpers import COLORS, SAMPLE, read_grids, render_pixels, run

addon = helpers.addon  # the fixtures, shared
loaded = helpers.loaded

# --- the light grid, bpy-free -----------------------------------------------------------------


def test_optical_depth_of_a_slab_follows_its_thickness_and_slant():
    sigma = np.zeros((12, 40, 30), np.float32)
    sigma[:, :, 10:20] = 0.1  # a slab 10 voxels thick along k, 0.1 per mm
    axes = np.eye(3) * 2.0  # 2 mm voxels
    up = transmittance.optical_depth(sigma, np.array([0.0, 0.0, 1.0]), axes)
    # towards +k: the whole slab's 20 mm below it, half a voxel's worth in its top voxel
    assert up[6, 10, 5] == pytest.approx(2.0, rel=1e-5)
    assert up[6, 10, 19] == pytest.approx(0.1, rel=1e-5)
    assert up[6, 10, 25] == 0.0  # above the slab: nothing between it and the light
    down = transmittance.optical_depth(sigma, np.array([0.0, 0.0, -1.0]), axes)
    assert down[6, 10, 25] == pytest.approx(2.0, rel=1e-5) and down[6, 10, 5] == 0.0
    slant = transmittance.optical_depth(sigma, np.array([0.0, 1.0, 1.0]), axes)
    assert slant[6, 5, 5] == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-4)


def test_sky_directions_are_unit_and_balanced():
    d = transmittance.sky_directions()
    assert d.shape == (transmittance.SKY_DIRECTIONS, 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.abs(d.mean(axis=0)).max() < 0.05  # as many towards every side


def _two_cubes(tmp_path: Path, sigma: float = 0.5) -> Path:
    """Combined grids of two 8 mm cubes along x (1 mm voxels): the "near" one at x 20..27
    and the "far" one at x 0..7, white."""
    from label_volumes.convert.vdb import openvdb

    vdb = openvdb()
    parts = []
    for name, x0 in (("far", 0), ("near", 20)):
        grid = vdb.FloatGrid()
        block = np.zeros((28, 8, 8), np.float32)
        block[x0 : x0 + 8] = 1.0
        grid.copyFromArray(block)
        grid.name = "density"
        path = tmp_path / f"{name}.vdb"
        vdb.write(str(path), grids=[grid])
        parts.append(Part(path, sigma, (1.0, 1.0, 1.0)))
    return combine_grids(parts, tmp_path / "combined.vdb").path


def _light_at(path: Path, xyz_mm: tuple[float, float, float]) -> float:
    grid = next(g for g in read_grids(path) if g.name == shadow.LIGHT_GRID)
    ijk = tuple(round(v) for v in grid.transform.worldToIndex(xyz_mm))
    return float(grid.getConstAccessor().getValue(ijk)[0])


def test_a_sun_lights_the_near_cube_and_shadows_the_far_one(tmp_path):
    path = _two_cubes(tmp_path)
    sun = shadow.Sun((1.0, 0.0, 0.0), (4 * math.pi, 4 * math.pi, 4 * math.pi))  # E/(4 pi) = 1
    out = tmp_path / "lit.vdb"
    shadow.write_light_grid(path, shadow.Lighting((sun,), (0.0, 0.0, 0.0), orders=1), out)
    assert {g.name for g in read_grids(out)} >= {"extinction", "emission_r", "light"}
    # the near cube's sunny face: half a voxel of its own extinction in front of it
    assert _light_at(out, (27.0, 4.0, 4.0)) == pytest.approx(math.exp(-0.25), rel=0.02)
    # the far cube's sunny face: behind the near cube's 8 mm at 0.5 per mm
    assert _light_at(out, (7.0, 4.0, 4.0)) == pytest.approx(math.exp(-4.25), rel=0.05)
    # a sun from the other side lights the far cube instead
    back = shadow.Sun((-1.0, 0.0, 0.0), sun.irradiance)
    out2 = tmp_path / "lit2.vdb"
    shadow.write_light_grid(path, shadow.Lighting((back,), (0.0, 0.0, 0.0), orders=1), out2)
    assert _light_at(out2, (0.0, 4.0, 4.0)) == pytest.approx(math.exp(-0.25), rel=0.02)


def test_a_clip_removes_the_shadow_of_what_it_cuts_away(tmp_path):
    path = _two_cubes(tmp_path)
    sun = shadow.Sun((1.0, 0.0, 0.0), (4 * math.pi,) * 3)
    # a plane keeping x <= 12 (local z = 12 - x): the near cube is cut away
    keep_low_x = ((0.0, 0.0, -1.0, 0.0), (0.0, 1.0, 0.0, 0.0), (-1.0, 0.0, 0.0, 12.0),
                  (0.0, 0.0, 0.0, 1.0))  # fmt: skip
    clip = shadow.Clip("plane", False, keep_low_x)
    out = tmp_path / "clipped.vdb"
    lighting = shadow.Lighting((sun,), (0.0, 0.0, 0.0), orders=1, clips=(clip,))
    shadow.write_light_grid(path, lighting, out)
    assert _light_at(out, (7.0, 4.0, 4.0)) == pytest.approx(math.exp(-0.25), rel=0.02)


def test_the_world_lights_an_open_face_half_and_more_orders_add_light(tmp_path):
    path = _two_cubes(tmp_path)
    out1, out3 = tmp_path / "w1.vdb", tmp_path / "w3.vdb"
    shadow.write_light_grid(path, shadow.Lighting((), (1.0, 1.0, 1.0), orders=1), out1)
    shadow.write_light_grid(path, shadow.Lighting((), (1.0, 1.0, 1.0), orders=3), out3)
    face = _light_at(out1, (27.0, 4.0, 4.0))
    assert 0.2 < face < 0.5  # half the sky, through half a voxel's extinction (slanted)
    assert _light_at(out1, (24.0, 4.0, 4.0)) < 0.5 * face  # deeper inside: darker
    # white albedo: orders 2 and 3 add (ESCAPE^i) of the thinned medium's light
    assert face < _light_at(out3, (27.0, 4.0, 4.0)) < face * (1 + 0.5 + 0.25) * 1.5


def test_the_light_key_follows_lights_and_clips():
    a = shadow.Lighting((shadow.Sun((0.0, 0.0, 1.0), (3.0, 3.0, 3.0)),), (1.0, 1.0, 1.0))
    b = shadow.Lighting((shadow.Sun((0.0, 0.1, 0.99), (3.0, 3.0, 3.0)),), (1.0, 1.0, 1.0))
    clip = shadow.Clip("plane", False, tuple(tuple(r) for r in np.eye(4)))
    c = shadow.Lighting(a.suns, a.world, clips=(clip,))
    keys = {shadow.light_key("k", x) for x in (a, b, c)}
    assert len(keys) == 3 and shadow.light_key("k", a) == shadow.light_key("k", a)
    assert shadow.light_key("k", a) != shadow.light_key("other grids", a)


# --- renders ----------------------------------------------------------------------------------


@pytest.fixture
def lit_scene(blender, tmp_path, monkeypatch):
    """Two white cubes side by side along x, a sun shining from +x along the row, a black
    world: the left cube lies in the right one's shadow."""
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    s = Scene(blender, tmp_path)
    s.background((0.0, 0.0, 0.0))
    for label, x in ((1, -20.0), (2, 20.0)):
        obj = s.structure(f"c{label}", 16, (x, 0.0, 0.0), color_srgb=(1.0, 1.0, 1.0), alpha=0.3)
        obj["lv_label"] = label
    sun = blender.data.objects.new("Sun", blender.data.lights.new("Sun", "SUN"))
    sun.data.energy = 10.0
    sun.rotation_euler = (0.0, math.pi / 2, 0.0)  # its light travels along -x
    s.scene.collection.objects.link(sun)
    materials.set_shading(s.material, "lit")
    return s


def _cube_mean(px: np.ndarray, left: bool) -> float:
    """Mean brightness of a cube's image (48 px over 100 mm: x -20 is column 14)."""
    cols = slice(11, 17) if left else slice(31, 37)
    return float(px[21:27, cols, :3].mean())


@pytest.mark.render
def test_a_structure_in_anothers_shadow_is_darker(lit_scene):
    volumes = combined.choose_volumes(lit_scene.root)
    assert volumes.combined == 2 and volumes.lit is not None and not volumes.traced
    mat = combined.combined_object(lit_scene.root).data.materials[0]
    assert mat.node_tree.nodes[materials.SHADOWED_NODE].outputs[0].default_value == 1.0
    assert mat.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 0.0
    shadowed = lit_scene.render()
    assert _cube_mean(shadowed, left=False) > 0.3  # the sunlit cube
    lit_scene.bpy.data.objects["c2"].hide_render = True  # the blocker gone
    again = combined.choose_volumes(lit_scene.root)
    assert again.lit is not None  # another look: its light grid built anew
    unshadowed = lit_scene.render()
    assert _cube_mean(unshadowed, left=True) > 0.3
    assert _cube_mean(shadowed, left=True) < 0.5 * _cube_mean(unshadowed, left=True)
    # the sunny side of a cube is brighter than the side away from the sun
    row = unshadowed[22:27, 11:19, :3].mean(axis=(0, 2))  # the left cube, x -27 .. -12
    assert row[-2:].mean() > row[:2].mean() + 0.05


@pytest.mark.render
def test_fast_lit_is_close_to_path_traced_lit(lit_scene):
    """One cube of a mid colour, in the sun and a dim grey world (inside the outline: the
    outline itself is where the few samples of either render differ most)."""
    from label_volumes.addon.scene.look import set_structure_look

    bpy = lit_scene.bpy
    bpy.data.objects["c2"].hide_render = True
    set_structure_look(bpy.data.objects["c1"], color_srgb=(0.9, 0.7, 0.5))
    lit_scene.background((0.2, 0.2, 0.2))
    lit_scene.scene.cycles.samples = 16
    combined.choose_volumes(lit_scene.root)
    fast = lit_scene.render()
    materials.set_shading(lit_scene.material, "lit-traced")
    volumes = combined.choose_volumes(lit_scene.root)
    assert volumes.lit is None
    cy = lit_scene.scene.cycles
    cy.samples, cy.volume_bounces, cy.max_bounces = 64, 2, 8
    traced = lit_scene.render()
    inside = np.zeros(traced.shape[:2], bool)
    inside[21:28, 11:18] = True  # the cube: x -28 .. -12, z -8 .. 8, less a pixel all round
    rmse = np.sqrt(((fast[..., :3] - traced[..., :3])[inside] ** 2).mean())
    assert rmse < 15 / 255, f"RMSE {255 * rmse:.1f}/255"


@pytest.mark.render
def test_lights_it_cannot_stand_in_for_fall_back_to_path_tracing(lit_scene):
    from label_volumes.addon.render.job_scene import trace_where_needed

    bpy = lit_scene.bpy
    point = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    lit_scene.scene.collection.objects.link(point)
    volumes = [combined.choose_volumes(lit_scene.root)]
    assert volumes[0].traced == "point lights need path tracing"
    assert "lit shading path-traced (point lights need path tracing)" in volumes[0].line()
    mat = combined.combined_object(lit_scene.root).data.materials[0]
    assert mat.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 1.0
    settings = RenderSettings(preset="draft", size=(48, 48), shading="lit")
    assert trace_where_needed(lit_scene.scene, settings, volumes, apply_preset=True,
                              keep_world=True)  # fmt: skip
    assert lit_scene.scene.cycles.samples == PRESETS["draft"].lit_samples
    assert lit_scene.scene.cycles.volume_bounces > 0
    point.hide_render = True  # gone from the render: fast again
    assert not combined.choose_volumes(lit_scene.root).traced


@pytest.mark.render
def test_the_command_line_renders_lit_and_reuses_the_light_grid(
    blender, capsys, tmp_path, monkeypatch
):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "lit.png"
    args = ("render", SAMPLE, "--colors", COLORS, "--shading", "lit", "--preset", "draft",
            "--size", "64", "64", "-o", str(out))  # fmt: skip
    code, text, err = run(capsys, *args)
    assert code == 0, err
    assert "light grid in" in text + err
    first = render_pixels(blender, out)[..., :3]
    assert (np.abs(first - first[0, 0]).sum(-1) > 0.1).sum() > 200  # the atlas shows
    code, text, err = run(capsys, *args)
    assert code == 0 and "light grid in" not in text + err  # found in the render cache
    lit_files = list((tmp_path / "cache" / "combined").glob("*-lit-*.vdb"))
    assert len(lit_files) == 1
    emission = tmp_path / "emission.png"
    code, _, err = run(capsys, *[a for a in args[:-1] if a not in ("--shading", "lit")],
                       str(emission))  # fmt: skip
    assert code == 0, err
    flat = render_pixels(blender, emission)[..., :3]
    assert np.abs(first - flat).mean() > 0.02  # lit is not the emission picture


# --- edits under lit shading ------------------------------------------------------------------


@pytest.mark.render
def test_every_edit_shows_under_lit_shading(blender, tmp_path, monkeypatch):
    """Look edits, clip moves and the sun turning each rebuild the light grid (a line says
    so) and change the picture."""
    from test_combined_edits import CHANGED, Renders, sample_job

    from label_volumes.addon.render.job_scene import build_scene
    from label_volumes.addon.scene import clip
    from label_volumes.addon.scene.build import place_camera
    from label_volumes.addon.scene.look import set_structure_look

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    scene = blender.data.scenes[0]
    atlas = build_scene(sample_job(tmp_path, shading="lit"), scene, {})
    place_camera(scene, atlas, None)
    render = Renders(scene, tmp_path)
    s = atlas.structures
    sun = next(o for o in scene.objects if o.type == "LIGHT")
    lines: list[str] = []

    def lit() -> np.ndarray:
        lines.clear()
        combined.prepare_volumes(scene, lines.append)
        return render()

    before = lit()
    planes = []

    def add_plane() -> None:
        planes.append(clip.add_clip_plane(atlas.root, (-12.0, 0.0, 55.0), (1.0, 0.0, 0.0)))

    edits = [
        ("opacity", lambda: set_structure_look(s[2], alpha=0.02)),
        ("colour", lambda: set_structure_look(s[3], color_srgb=(0.0, 1.0, 0.0))),
        ("visibility", lambda: set_structure_look(s[3], visible=False)),
        ("a clip plane", add_plane),
        ("the clip moved", lambda: setattr(planes[0], "location", (-4.0, 0.0, 55.0))),
        ("the sun turned", lambda: setattr(sun, "rotation_euler", (0.0, -1.2, 0.0))),
    ]
    for what, edit in edits:
        edit()
        after = lit()
        shown = (after.min(-1) < 250) | (before.min(-1) < 250)
        change = float(np.abs(after - before).mean(-1)[shown].mean())
        assert change >= CHANGED, f"{what}: the render changed by {change:.1f} levels only"
        assert any("light grid in" in line for line in lines), (what, lines)
        before = after
    lit()
    assert not any("light grid in" in line for line in lines)  # nothing changed: reused


@pytest.mark.render
def test_a_panel_edit_shows_under_lit_shading(loaded, tmp_path):
    import bpy
    from test_combined_edits import CHANGED

    from helpers import read_rgb_levels, structure_items

    root = loaded
    scene = bpy.context.scene
    scene.label_volumes.render_size = (64, 64)
    root.label_volumes.shading = "lit"
    first, second = tmp_path / "first.png", tmp_path / "second.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(first)) == {"FINISHED"}
    lit_files = Path(os.environ["LABEL_VOLUMES_CACHE"]) / "combined"
    assert len(list(lit_files.glob("*-lit-*.vdb"))) == 1  # rendered with a light grid
    assert scene.cycles.max_bounces == 0  # as emission-absorption
    for item in structure_items(root).values():
        if item.object is not None and int(item.object["lv_label"]) in (2, 3):
            item.opacity = 0.02
    assert bpy.ops.label_volumes.render_still(filepath=str(second)) == {"FINISHED"}
    assert len(list(lit_files.glob("*-lit-*.vdb"))) == 2
    a, b = read_rgb_levels(first), read_rgb_levels(second)
    shown = (a.min(-1) < 250) | (b.min(-1) < 250)
    assert np.abs(a - b).mean(-1)[shown].mean() >= CHANGED

"""The transfer-function material: exact emission-absorption physics, measured in Cycles renders.

Scenes are tiny: VDB cubes of density 1 written with openvdb (1 mm voxels, grid "density")
under an atlas root scaled 0.001, an orthographic camera looking along +Y through the origin,
48 px, 4 samples, biased ray marching, view transform Standard. Each render takes well under
a second on the CPU. A missing snapshot fails; LV_UPDATE_SNAPSHOTS=1 writes tests/snapshots/
(see helpers.check_snapshot).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.plan.transfer import MAX_ALPHA, extinction_per_mm, opacity_per_unit
from label_volumes.addon.scene.look import set_structure_look
from label_volumes.convert.colors import linear_to_srgb

from helpers import UPDATE_SNAPSHOTS_ENV, check_snapshot

__all__ = ["Scene", "centre", "check_snapshot", "write_cube"]  # test_clip.py imports them

SIZE = 48
MM_PER_PX = 100.0 / SIZE  # ortho_scale 0.1 m = 100 mm across
TOL = 4.0 / 255.0


# --- scene helpers (test_clip.py imports them) ----------------------------------------------


def write_cube(path: Path, size_mm: int, center_mm: tuple[float, float, float]) -> Path:
    """A FOG_VOLUME FloatGrid "density" = 1 on a cube of size_mm 1 mm voxels around center."""
    from label_volumes.convert.vdb import openvdb

    vdb = openvdb()
    grid = vdb.FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(np.ones((size_mm,) * 3, dtype=np.float32)))
    grid.gridClass = vdb.GridClass.FOG_VOLUME
    grid.name = "density"
    m = np.eye(4)
    m[3, :3] = np.asarray(center_mm, dtype=float) - (size_mm - 1) / 2.0  # row-vector convention
    grid.transform = vdb.createLinearTransform(m.tolist())
    vdb.write(str(path), grids=[grid])
    return path


class Scene:
    """An atlas root, the atlas material, a camera, a world colour and a render-to-pixels."""

    def __init__(self, bpy, tmp_path: Path):
        from label_volumes.addon.scene import volume_material as materials

        self.bpy, self.tmp = bpy, tmp_path
        self.scene = scene = bpy.data.scenes[0]
        self.root = bpy.data.objects.new("Atlas", None)
        scene.collection.objects.link(self.root)
        self.root.scale = (0.001, 0.001, 0.001)
        self.material = materials.atlas_material("LV Atlas", self.root)
        cam = bpy.data.cameras.new("Camera")
        cam.type = "ORTHO"
        cam.ortho_scale = 0.1
        cam.clip_end = 10.0
        cam_obj = bpy.data.objects.new("Camera", cam)
        scene.collection.objects.link(cam_obj)
        cam_obj.location = (0.0, -1.0, 0.0)
        cam_obj.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looks along +Y
        scene.camera = cam_obj
        scene.world = bpy.data.worlds.new("World")
        self.background((1.0, 1.0, 1.0))
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = 4
        scene.cycles.volume_biased = True
        scene.cycles.use_denoising = False
        scene.render.resolution_x = scene.render.resolution_y = SIZE
        scene.render.resolution_percentage = 100
        scene.render.dither_intensity = 0.0
        scene.view_settings.view_transform = "Standard"
        scene.render.image_settings.file_format = "PNG"
        self.count = 0

    def background(self, rgb: tuple[float, float, float]) -> None:
        """Set the world's Background colour (scene-linear)."""
        node = self.scene.world.node_tree.nodes["Background"]
        node.inputs["Color"].default_value = (*rgb, 1.0)

    def structure(self, name: str, size_mm: int, center_mm=(0.0, 0.0, 0.0), **look):
        """A volume object under the root with the atlas material and set_structure_look(look)."""
        from label_volumes.addon.scene import volume_material as materials

        bpy = self.bpy
        path = write_cube(self.tmp / f"{name}.vdb", size_mm, center_mm)
        volume = bpy.data.volumes.new(name)
        volume.filepath = str(path)
        volume.grids.load()
        assert volume.grids.is_loaded, volume.grids.error_message
        obj = bpy.data.objects.new(name, volume)
        self.scene.collection.objects.link(obj)
        obj.parent = self.root
        materials.assign_material(obj, self.material)
        set_structure_look(obj, **look)
        return obj

    def render(self) -> np.ndarray:
        """Render a still to PNG and return its pixels as (rows, cols, RGBA) floats (sRGB)."""
        bpy = self.bpy
        self.count += 1
        path = self.tmp / f"render_{self.count}.png"
        self.scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(str(path))
        w, h = image.size
        px = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(px)
        bpy.data.images.remove(image)
        return px.reshape(h, w, 4)


def centre(px: np.ndarray) -> np.ndarray:
    """The RGB of the pixel at the image centre (averaged over the central 2 x 2)."""
    h, w = px.shape[:2]
    return px[h // 2 - 1 : h // 2 + 1, w // 2 - 1 : w // 2 + 1, :3].mean(axis=(0, 1))


@pytest.fixture
def scene(blender, tmp_path):
    return Scene(blender, tmp_path)


def test_a_missing_snapshot_fails_unless_asked_to_write_it(tmp_path, monkeypatch):
    monkeypatch.delenv(UPDATE_SNAPSHOTS_ENV, raising=False)
    with pytest.raises(pytest.fail.Exception, match=r"no snapshot .*new\.json: write it with"):
        check_snapshot("new", {"a": 1}, tmp_path)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setenv(UPDATE_SNAPSHOTS_ENV, "1")
    check_snapshot("new", {"a": 1}, tmp_path)
    monkeypatch.delenv(UPDATE_SNAPSHOTS_ENV)
    check_snapshot("new", {"a": 1}, tmp_path)
    with pytest.raises(AssertionError):
        check_snapshot("new", {"a": 2}, tmp_path)


# --- transfer.py ---------------------------------------------------------------------------


def test_extinction_per_mm_matches_vtk_opacity():
    assert extinction_per_mm(0.25, 1.0) == pytest.approx(-math.log(0.75))  # the seed: 0.288
    assert extinction_per_mm(0.25, 2.0) == pytest.approx(-math.log(0.75) / 2)
    assert extinction_per_mm(0.0, 1.0) == 0.0
    assert opacity_per_unit(extinction_per_mm(0.3, 0.5), 0.5) == pytest.approx(0.3)
    assert opacity_per_unit(-math.log(0.7) / 0.5, 0.5) == pytest.approx(0.3)  # 1 - exp(-s d)


def test_extinction_alpha_one_is_large_and_finite():
    s = extinction_per_mm(1.0, 1.0)
    assert math.isfinite(s)
    assert s == pytest.approx(-math.log(1.0 - MAX_ALPHA)) == pytest.approx(13.8155, abs=1e-3)
    assert extinction_per_mm(1.0, 0.5) == pytest.approx(2 * s)


@pytest.mark.parametrize(("alpha", "d"), [(-0.1, 1), (1.01, 1), (math.nan, 1), (0.5, 0), (0.5, -1)])
def test_extinction_rejects_bad_input(alpha, d):
    what = "opacity must be in" if d == 1 else "unit distance must be a positive number of mm"
    with pytest.raises(ValueError, match=rf"^{what}"):
        extinction_per_mm(alpha, d)


# --- material structure --------------------------------------------------------------------


def test_atlas_material_snapshot(scene):
    from label_volumes.addon.scene import volume_material as materials
    from label_volumes.addon.scene.nodes import tree_snapshot

    mat = scene.material
    assert materials.atlas_material("LV Atlas") is mat  # get, not a second material
    assert mat.cycles.volume_interpolation == "LINEAR"
    assert materials.shading(mat) == "emission"
    check_snapshot("atlas_material", tree_snapshot(mat.node_tree))
    materials.set_shading(mat, "lit")
    materials.set_edge_emphasis(mat, 0.5)
    snap = tree_snapshot(mat.node_tree)
    assert snap["nodes"]["Lit"]["outputs"] == {"Value": 1.0}
    assert snap["nodes"]["Edge Strength"]["outputs"] == {"Value": 0.5}
    materials.rebuild(mat)  # keeps mode, edge strength and clip group
    assert tree_snapshot(mat.node_tree) == snap
    with pytest.raises(ValueError, match=r"^shading mode must be one of .*, got 'phong'$"):
        materials.set_shading(mat, "phong")
    with pytest.raises(ValueError, match=r"^edge emphasis must be in \[0, 1\], got 1.5$"):
        materials.set_edge_emphasis(mat, 1.5)


def test_set_structure_look_properties(scene):

    obj = scene.structure("s", 4, color_srgb=(0.2, 0.6, 0.9), alpha=0.25, unit_distance_mm=2.0)
    assert obj["lv_extinction"] == pytest.approx(-math.log(0.75) / 2.0)
    assert list(obj["lv_color"]) == pytest.approx([0.0331, 0.3185, 0.7874], abs=1e-4)
    assert obj["lv_clipped"] == 1.0
    set_structure_look(obj, alpha=0.5)  # keeps colour and unit distance
    assert obj["lv_extinction"] == pytest.approx(-math.log(0.5) / 2.0)
    assert list(obj["lv_color_srgb"]) == pytest.approx([0.2, 0.6, 0.9])
    set_structure_look(obj, visible=False, clipped=False)
    assert obj.hide_render and obj.hide_viewport and obj["lv_clipped"] == 0.0
    with pytest.raises(ValueError, match=r"^opacity must be in \[0, 1\], got 2.0$"):
        set_structure_look(obj, alpha=2.0)
    with pytest.raises(ValueError, match=r"^color_srgb must be 3 values in 0..1, got \(1.0, 0.0\)"):
        set_structure_look(obj, color_srgb=(1.0, 0.0))
    assert obj["lv_alpha"] == 0.5  # nothing written by the failed calls


# --- renders -------------------------------------------------------------------------------


def test_slab_and_opaque_colour_are_exact_and_edits_need_no_rebuild(scene):
    """The transfer function's physics, once (test_render_cli.py checks it end to end).

    40 mm at alpha 0.05 / mm, pure red on white: R = 1, G = B = T = 0.95 ** 40; at 0.02 / mm
    0.98 ** 40; alpha 1 on black shows the table colour exactly; a hidden structure nothing.
    Every edit is a property the shared material reads: its node tree never changes.
    """
    from label_volumes.addon.scene.nodes import tree_snapshot

    obj = scene.structure("cube", 40, color_srgb=(1.0, 0.0, 0.0), alpha=0.05, unit_distance_mm=1)
    before = tree_snapshot(scene.material.node_tree)
    r, g, b = centre(scene.render())
    expected = linear_to_srgb(0.95**40)  # 0.394
    assert r == pytest.approx(1.0, abs=TOL)
    assert g == pytest.approx(expected, abs=TOL)
    assert b == pytest.approx(expected, abs=TOL)
    set_structure_look(obj, alpha=0.02)
    assert centre(scene.render())[1] == pytest.approx(linear_to_srgb(0.98**40), abs=TOL)  # 0.70
    scene.background((0.0, 0.0, 0.0))
    color = (0.2, 0.6, 0.9)
    set_structure_look(obj, color_srgb=color, alpha=1.0)
    assert centre(scene.render()) == pytest.approx(color, abs=TOL)
    set_structure_look(obj, visible=False)
    assert centre(scene.render()) == pytest.approx((0.0, 0.0, 0.0), abs=TOL)
    assert tree_snapshot(scene.material.node_tree) == before  # nothing was rebuilt


def test_lit_mode_responds_to_light_emission_does_not(scene):
    from label_volumes.addon.scene import volume_material as materials

    bpy = scene.bpy
    scene.background((0.0, 0.0, 0.0))
    scene.structure("cube", 40, color_srgb=(1.0, 1.0, 1.0), alpha=0.1)
    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = 3.0
    sun = bpy.data.objects.new("Sun", sun_data)
    sun.rotation_euler = (math.pi / 2, 0.0, 0.0)  # shines along +Y, from behind the camera

    def brightness() -> float:
        px = scene.render()
        return float(px[16:32, 16:32, :3].mean())  # inside the cube's 19 px square

    materials.set_shading(scene.material, "lit")
    dark = brightness()
    scene.scene.collection.objects.link(sun)
    lit = brightness()
    assert dark < 0.02
    assert lit > dark + 0.2

    materials.set_shading(scene.material, "emission")
    with_sun = brightness()
    scene.scene.collection.objects.unlink(sun)
    without_sun = brightness()
    assert with_sun > 0.5
    assert with_sun == pytest.approx(without_sun, abs=TOL)


def test_edge_emphasis_fades_interiors(scene):
    """Edge emphasis 1 keeps only the d ~ 1/2 shell: the centre ray gets far more transparent."""
    from label_volumes.addon.scene import volume_material as materials

    scene.structure("cube", 40, color_srgb=(1.0, 0.0, 0.0), alpha=0.05)
    g_off = centre(scene.render())[1]
    materials.set_edge_emphasis(scene.material, 1.0)
    g_full = centre(scene.render())[1]
    materials.set_edge_emphasis(scene.material, 0.5)
    g_half = centre(scene.render())[1]
    assert g_off < 0.5  # the whole slab absorbs (its exact value: the slab test above)
    assert g_full > 0.9  # only two ~1 mm boundary ramps left on the centre ray
    assert g_off < g_half < g_full


def test_material_without_root_has_no_clipping_until_given_a_group(blender):
    from label_volumes.addon.scene import clip
    from label_volumes.addon.scene import volume_material as materials
    from label_volumes.addon.scene.nodes import input_socket

    bpy = blender
    mat = materials.atlas_material("Loose")
    assert mat.node_tree.nodes["Clip Mask"].node_tree is None
    assert not input_socket(mat.node_tree.nodes["Clip Factor"], "B_Float").is_linked
    root = bpy.data.objects.new("Root", None)
    bpy.data.scenes[0].collection.objects.link(root)
    materials.use_clip_group(mat, clip.clip_group(root))
    assert input_socket(mat.node_tree.nodes["Clip Factor"], "B_Float").is_linked
    assert materials.atlas_material("Loose", root) is mat

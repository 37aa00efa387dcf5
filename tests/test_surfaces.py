"""Surfaces in Blender: mesh objects beside the volumes, a live surface material, clipped alike.

Two 20 mm cubes of 1 mm voxels (label 1 at x = -20 mm, label 2 at x = +20 mm) in a label field
written with SimpleITK, converted by the converter, seen along +Y by an orthographic camera
100 mm across at 48 px (2.08 mm a pixel), draft preset, view transform Standard: the renders
take well under a second each. Colours are compared in 8-bit sRGB within 4/255.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.scene.look import set_structure_look
from label_volumes.convert.colors import linear_to_srgb, srgb_to_linear

from helpers import COLORS, SAMPLE, check_snapshot, run

pytestmark = pytest.mark.render

SIZE = 48
TOL = 4.0 / 255.0
LEFT = (204, 51, 25)  # table colours, 8-bit sRGB
RIGHT = (25, 204, 51)


def write_field(folder: Path) -> tuple[Path, Path]:
    """The two-cube label field (.mha) and its colour table."""
    import SimpleITK as sitk

    a = np.zeros((64, 40, 40), np.uint8)  # x, y, z: 1 mm voxels, centred on the origin
    a[2:22, 10:30, 10:30] = 1  # x -30..-10 mm
    a[42:62, 10:30, 10:30] = 2  # x 10..30 mm
    img = sitk.GetImageFromArray(np.ascontiguousarray(a.transpose(2, 1, 0)))
    img.SetOrigin((-31.5, -19.5, -19.5))
    path = folder / "cubes.mha"
    sitk.WriteImage(img, str(path))
    table = folder / "cubes.txt"
    table.write_text(f"1,left,{','.join(map(str, LEFT))}\n2,right,{','.join(map(str, RIGHT))}\n")
    return path, table


def convert_cubes(folder: Path, meshes: bool = False) -> Path:
    """The cubes converted into ``folder``/atlas (with meshes, or without: made on demand)."""
    from label_volumes.convert.mesh.export import MeshOptions
    from label_volumes.convert.pipeline import ConvertOptions, convert

    folder.mkdir(parents=True, exist_ok=True)
    source, table = write_field(folder)
    options = ConvertOptions(colors=table, treat_as_labels=True,
                             meshes=MeshOptions() if meshes else None)  # fmt: skip
    convert(source, folder / "atlas", options)
    return folder / "atlas"


@pytest.fixture(scope="module")
def cubes(tmp_path_factory) -> Path:
    """A converted cubes atlas with its meshes (made by ``convert --meshes``)."""
    return convert_cubes(tmp_path_factory.mktemp("cubes"), meshes=True)


class View:
    """The loaded atlas, the camera along +Y, render settings, and renders to pixels."""

    def __init__(self, bpy, folder: Path, tmp: Path, background=(1.0, 1.0, 1.0)):
        from label_volumes.addon.plan.jobs import RenderSettings
        from label_volumes.addon.render.job_scene import prepare_render
        from label_volumes.addon.scene import atlas

        self.bpy, self.tmp, self.count = bpy, tmp, 0
        self.scene = bpy.data.scenes[0]
        self.atlas = atlas.load_atlas(folder, scene=self.scene)
        self.left, self.right = self.atlas.structures[1], self.atlas.structures[2]
        prepare_render(self.scene, RenderSettings(preset="draft", size=(SIZE, SIZE),
                       background=background), apply_preset=True, keep_world=False)  # fmt: skip
        self.scene.cycles.samples = 4
        cam = bpy.data.cameras.new("Camera")
        cam.type, cam.ortho_scale, cam.clip_end = "ORTHO", 0.1, 10.0
        obj = bpy.data.objects.new("Camera", cam)
        self.scene.collection.objects.link(obj)
        obj.location, obj.rotation_euler = (0.0, -1.0, 0.0), (math.pi / 2, 0.0, 0.0)
        self.scene.camera = obj

    def look(self, **look) -> None:
        """set_structure_look on both cubes, then surfaces made where asked for."""
        from label_volumes.addon.scene import surfaces

        for obj in (self.left, self.right):
            set_structure_look(obj, **look)
        surfaces.ensure_surfaces(self.atlas.root)

    def render(self) -> np.ndarray:
        """(rows, cols, RGBA) sRGB floats of a render."""
        from label_volumes.addon.scene import surfaces

        surfaces.prepare_scene(self.scene, self.atlas.root)
        self.count += 1
        path = self.tmp / f"render_{self.count}.png"
        self.scene.render.filepath = str(path)
        self.bpy.ops.render.render(write_still=True)
        image = self.bpy.data.images.load(str(path))
        px = np.empty(SIZE * SIZE * 4, dtype=np.float32)
        image.pixels.foreach_get(px)
        self.bpy.data.images.remove(image)
        return px.reshape(SIZE, SIZE, 4)[::-1]  # row 0 at the top


def at_mm(px: np.ndarray, x_mm: float) -> np.ndarray:
    """Mean RGB of the 2 x 2 pixels around (x_mm, z = 0)."""
    col = round(SIZE / 2 + x_mm * SIZE / 100.0)
    return px[SIZE // 2 - 1 : SIZE // 2 + 1, col - 1 : col + 1, :3].mean(axis=(0, 1))


def counts(px: np.ndarray) -> tuple[int, int]:
    """(left, right) pixel counts: reddish and greenish pixels."""
    r, g = px[..., 0], px[..., 1]
    return int(((r > 0.5) & (g < 0.5)).sum()), int(((g > 0.5) & (r < 0.5)).sum())


def srgb(rgb8) -> np.ndarray:
    return np.asarray(rgb8, dtype=float) / 255.0


def test_opaque_flat_surface_is_its_table_colour_and_half_alpha_blends_over_white(
    blender, cubes, tmp_path
):
    from label_volumes.addon.scene import surfaces

    view = View(blender, cubes, tmp_path, background=(0.0, 0.0, 0.0))
    view.look(display="surface", surface_alpha=1.0)
    made = surfaces.surface_objects(view.atlas.root)
    assert sorted(made) == [1, 2] and made[1].name == "left surface"
    assert made[1].parent == view.atlas.root and view.atlas.collection in made[1].users_collection
    assert view.left.hide_render and not made[1].hide_render  # surface only
    px = view.render()
    cycles = view.scene.cycles  # layered translucent surfaces: no roulette on their bounces
    assert cycles.min_transparent_bounces == cycles.transparent_max_bounces >= 64
    assert at_mm(px, -20.0) == pytest.approx(srgb(LEFT), abs=TOL)
    assert at_mm(px, 20.0) == pytest.approx(srgb(RIGHT), abs=TOL)
    assert at_mm(px, 0.0) == pytest.approx((0.0, 0.0, 0.0), abs=TOL)

    view2 = View(blender, cubes, tmp_path, background=(1.0, 1.0, 1.0))
    view2.look(display="surface", surface_alpha=0.5)
    px = view2.render()
    blend = [float(linear_to_srgb(0.5 * float(srgb_to_linear(c)) + 0.5)) for c in srgb(LEFT)]
    assert at_mm(px, -20.0) == pytest.approx(blend, abs=TOL)  # one layer, linear light


def test_display_compositing_blends_display_values(blender, cubes, tmp_path):
    """Under ``--compositing display`` (the volumes' VTK 5 blend) surfaces blend the same way."""
    from label_volumes.addon.plan.jobs import RenderSettings
    from label_volumes.addon.render.job_scene import prepare_render
    from label_volumes.addon.scene import volume_material as materials

    view = View(blender, cubes, tmp_path)
    materials.set_compositing(view.atlas.material, "display")
    prepare_render(view.scene, RenderSettings(preset="draft", size=(SIZE, SIZE),
                   compositing="display"), apply_preset=False, keep_world=False)  # fmt: skip
    view.look(display="surface", surface_alpha=0.5)
    blend = 0.5 * srgb(LEFT) + 0.5
    assert at_mm(view.render(), -20.0) == pytest.approx(blend, abs=TOL)


def test_surface_edits_are_live_and_need_no_rebuild(blender, cubes, tmp_path):
    from label_volumes.addon.scene import surfaces
    from label_volumes.addon.scene import volume_material as materials
    from label_volumes.addon.scene.nodes import tree_snapshot
    from label_volumes.addon.scene.surface_material import surface_material

    view = View(blender, cubes, tmp_path, background=(0.0, 0.0, 0.0))
    view.look(display="both", surface_alpha=1.0)
    material = surface_material(view.atlas.root)
    snap = tree_snapshot(material.node_tree)
    bsdf = snap["nodes"]["Lit BSDF"]  # only what we set: Blender 5.2 adds inputs and defaults
    bsdf["inputs"] = {"Roughness": bsdf["inputs"]["Roughness"]}
    check_snapshot("surface_material", snap)
    before = tree_snapshot(material.node_tree)
    volume_before = tree_snapshot(view.atlas.material.node_tree)
    assert not view.left.hide_render  # both: the volume stays

    set_structure_look(view.left, color_srgb=(0.1, 0.3, 0.9))
    assert at_mm(view.render(), -20.0) == pytest.approx((0.1, 0.3, 0.9), abs=TOL)
    view.scene.world.node_tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)
    set_structure_look(view.left, display="surface", surface_alpha=0.5)
    blend = [float(linear_to_srgb(0.5 * float(srgb_to_linear(c)) + 0.5)) for c in (0.1, 0.3, 0.9)]
    assert at_mm(view.render(), -20.0) == pytest.approx(blend, abs=TOL)
    set_structure_look(view.left, visible=False)
    assert at_mm(view.render(), -20.0) == pytest.approx((1.0, 1.0, 1.0), abs=TOL)
    assert not surfaces.structure_visible(view.left)
    materials.set_shading(view.atlas.material, "lit")  # the surfaces follow: Principled BSDF
    surfaces.prepare_scene(view.scene, view.atlas.root)
    assert material.node_tree.nodes["Lit"].outputs[0].default_value == 1.0
    materials.set_shading(view.atlas.material, "emission")
    surfaces.prepare_scene(view.scene, view.atlas.root)
    assert tree_snapshot(material.node_tree) == before  # nothing was rebuilt
    assert tree_snapshot(view.atlas.material.node_tree) == volume_before


def test_clip_plane_cuts_surfaces_exactly_like_volumes(blender, cubes, tmp_path):
    """The clip test of test_clip.py, once with volumes and once with surfaces."""
    from label_volumes.addon.scene import clip

    view = View(blender, cubes, tmp_path, background=(0.0, 0.0, 0.0))
    seen = {}
    for mode in ("volume", "surface"):
        view.look(display=mode, alpha=1.0, surface_alpha=1.0, clipped=True)
        full = counts(view.render())
        plane = clip.add_clip_plane(view.atlas.root, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
        cut = counts(view.render())
        plane.location.x = 20.0  # through the right cube's centre: no rebuild
        px = view.render()
        half = counts(px)
        green_cols = np.flatnonzero(((px[..., 1] > 0.5) & (px[..., 0] < 0.5)).any(axis=0))
        set_structure_look(view.right, clipped=False)  # exempt
        exempt = counts(view.render())
        set_structure_look(view.right, clipped=True)
        clip.remove_clip(plane)
        seen[mode] = (full, cut, half, exempt, int(green_cols[0]))
    for full, cut, half, exempt, _ in seen.values():
        assert full[0] > 80 and full[1] > 80  # ~10 x 10 px each
        assert cut == (0, full[1])  # keeps the +x side
        assert half[0] == 0 and 0.4 * full[1] < half[1] < 0.65 * full[1]
        assert exempt == (0, full[1])
    # The cut is in the same place: x = 20 mm lies in column 33 (18.75..20.83 mm). (The volumes'
    # anti-aliased edges at alpha 1 reach a voxel further out: their blobs are larger.)
    assert seen["volume"][4] == seen["surface"][4] == 33, seen
    ratio = {m: v[2][1] / v[0][1] for m, v in seen.items()}
    assert ratio["surface"] == pytest.approx(ratio["volume"], abs=0.08)


def test_meshes_are_made_on_demand_into_the_folder_or_the_cache(blender, tmp_path, monkeypatch):
    from label_volumes.addon.scene import atlas, mesh_files, surfaces
    from label_volumes.convert.manifest import read_manifest

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    folder = convert_cubes(tmp_path / "a")
    loaded = atlas.load_atlas(folder)
    assert surfaces.ensure_surfaces(loaded.root) == []  # all volumes: nothing read or made
    assert not (folder / "meshes").exists()
    lines = []
    for obj in loaded.structures.values():
        surfaces.set_surface_look(obj, display="surface")
    made = surfaces.ensure_surfaces(loaded.root, say=lines.append)
    assert len(made) == 2
    assert lines[0] == f"making meshes of 2 structures from cubes.mha into {folder} (once)"
    assert (folder / "meshes" / "atlas.glb").is_file()
    assert {s.mesh_file for s in read_manifest(folder).structures} == {"meshes/atlas.glb"}
    assert len(made[0].data.polygons) == read_manifest(folder).structure(1).triangle_count

    other = convert_cubes(tmp_path / "b")  # a folder we may not write: the cache
    monkeypatch.setattr(mesh_files.os, "access", lambda path, mode: False)
    files = mesh_files.mesh_files(other)
    assert all(p.parent.parent == tmp_path / "cache" for p in files.values())
    assert read_manifest(other).structures[0].mesh_file is None  # the folder is untouched
    assert mesh_files.mesh_files(other) == files  # made once


def test_save_and_reopen_keeps_surfaces(blender, cubes, tmp_path):
    from label_volumes.addon.scene import surfaces

    view = View(blender, cubes, tmp_path, background=(0.0, 0.0, 0.0))
    view.look(display="surface", surface_alpha=1.0)
    faces = {k: len(o.data.polygons) for k, o in surfaces.surface_objects(view.atlas.root).items()}
    path = tmp_path / "surfaces.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.open_mainfile(filepath=str(path))
    root = next(o for o in blender.data.objects if o.get("lv_atlas"))
    again = surfaces.surface_objects(root)
    assert {k: len(o.data.polygons) for k, o in again.items()} == faces
    vol = next(o for o in root.children if o.type == "VOLUME" and o["lv_label"] == 1)
    assert surfaces.display_of(vol) == "surface" and surfaces.surface_object(vol) == again[1]
    view.scene = blender.data.scenes[0]
    view.atlas.root = root
    assert at_mm(view.render(), -20.0) == pytest.approx(srgb(LEFT), abs=TOL)


def test_render_cli_look_surface_makes_meshes_once(tmp_path, monkeypatch, capsys):
    pytest.importorskip("bpy")
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    args = ["render", SAMPLE, "--colors", COLORS, "--size", "32", "32", "--preset", "draft",
            "--look", "surface", "--surface-opacity", "0.8"]  # fmt: skip
    code, _, err = run(capsys, *args, "-o", str(tmp_path / "a.png"))
    assert code == 0, err
    making = [line for line in err.splitlines() if line.startswith("making meshes")]
    cache = re.escape(str(tmp_path / "cache"))
    assert len(making) == 1 and re.fullmatch(
        rf"making meshes of 12 structures from sample_labels\.mha into {cache}/[^/]+ \(once\)",
        making[0],
    ), err
    px = np.asarray(__import__("helpers").read_rgb_levels(tmp_path / "a.png"))
    assert (px.min(axis=-1) < 200).sum() > 50  # the sample's surfaces on white
    code, _, err = run(capsys, *args, "-o", str(tmp_path / "b.png"),
                       "--structure", "*white*=volume", "--structure", "2=both:0.3")  # fmt: skip
    assert code == 0, err
    assert "making meshes" not in err  # the cache's atlas has them now
    manifest = json.loads(next((tmp_path / "cache").glob("*/atlas.json")).read_text())
    assert all(s["mesh_file"] for s in manifest["structures"])


def test_spec_items_and_toml_keys_for_surfaces(tmp_path):
    from label_volumes.addon.plan.jobs import parse_structure_spec
    from label_volumes.addon.plan.values import job_from_values
    from label_volumes.convert.errors import ArgumentError

    spec = parse_structure_spec("cortex*=surface:0.3,#ff0000")
    assert (spec.display, spec.surface_alpha, spec.color) == ("surface", 0.3, (1.0, 0.0, 0.0))
    assert parse_structure_spec("17=both").display == "both"
    assert parse_structure_spec("17=volume,0.1").alpha == 0.1
    for bad, reason in (
        ("17=surface:2", "'surface:2': a surface opacity in 0..1 goes with surface or both"),
        ("17=volume:0.5", "'volume:0.5': a surface opacity in 0..1 goes with surface or both"),
        ("17=surface:x", "'x' is not a surface opacity"),
    ):
        with pytest.raises(ArgumentError) as info:
            parse_structure_spec(bad)
        assert str(info.value) == f"--structure '{bad}': {reason}"
    values = {"source": SAMPLE, "output": "x.png", "look": "both", "surface_opacity": 0.4,
              "structure": {"1": "surface:0.2"}}  # fmt: skip
    job = job_from_values(values, tmp_path, "t.toml")
    assert (job.look, job.surface_opacity, job.structures[0].surface_alpha) == ("both", 0.4, 0.2)
    with pytest.raises(ArgumentError) as info:
        job_from_values({**values, "look": "mesh"}, tmp_path, "t.toml")
    assert str(info.value) == "t.toml: look must be one of volume, surface, both, got 'mesh'"
    with pytest.raises(ArgumentError) as info:
        job_from_values({**values, "surface_opacity": 1.5}, tmp_path, "t.toml")
    assert str(info.value) == "t.toml: --surface-opacity must be in 0..1"


@pytest.fixture
def registered(blender):
    """The add-on registered (the panel's properties and operators)."""
    import label_volumes

    label_volumes.register()
    yield blender
    label_volumes.unregister()


def test_panel_display_and_surface_opacity_per_structure_and_atlas_wide(registered, cubes):
    from label_volumes.addon.properties import groups as properties
    from label_volumes.addon.scene import atlas, surfaces

    bpy = registered
    loaded = atlas.load_atlas(cubes)
    properties.populate(loaded.root, loaded.manifest)
    settings = loaded.root.label_volumes
    bpy.context.scene.label_volumes.atlas = loaded.root
    left = next(item for item in settings.structures if item.label == 1)
    assert left.display == "volume" and surfaces.surface_objects(loaded.root) == {}
    left.display = "surface"  # loads the meshes (the folder has them)
    surface = surfaces.surface_object(loaded.structures[1])
    assert surface is not None and not surface.hide_render and loaded.structures[1].hide_render
    left.surface_opacity = 0.4
    assert surface["lv_surface_alpha"] == pytest.approx(0.4) and left.visible
    left.visible = False
    assert surface.hide_render and not left.visible
    settings.look = "both"
    settings.surface_opacity = 0.7
    right = loaded.structures[2]
    assert surfaces.display_of(right) == "both" and not right.hide_render
    assert surfaces.surface_object(right)["lv_surface_alpha"] == pytest.approx(0.7)
    assert bpy.ops.label_volumes.load_surfaces(look="surface") == {"FINISHED"}
    assert all(surfaces.display_of(o) == "surface" for o in loaded.structures.values())
    assert not left.visible  # hidden stays hidden

"""The combined volume renders what the structures' own volume objects render, exactly.

Cubes of density 1 under an atlas root (test_materials.py's scene: 1 mm voxels, orthographic
camera along +Y, 48 px, 4 samples of biased ray marching), rendered once as their own objects
and once through one combined volume (addon/scene/combined/volume.py): the transfer function's
physics (a slab's transmittance, opaque colours), clipping with structures exempt from it,
display compositing and lit shading come out the same; edge emphasis and a material of a
structure's own fall back to the objects. The sample atlas's edits are in
test_combined_edits.py, speckle in test_combined_speckle.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_materials import TOL, Scene, centre

from label_volumes.addon.scene import volume_material as materials
from label_volumes.addon.scene.combined import volume as combined
from label_volumes.addon.scene.look import set_structure_look
from label_volumes.convert.colors import linear_to_srgb

from helpers import check_snapshot

pytestmark = pytest.mark.render


@pytest.fixture
def scene(blender, tmp_path, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    return Scene(blender, tmp_path)


def structure(scene: Scene, label: int, *args, **look):
    """A structure of the scene, labelled (the combined volume takes labelled structures)."""
    obj = scene.structure(f"s{label}", *args, **look)
    obj["lv_label"] = label
    return obj


def both(scene: Scene) -> tuple[np.ndarray, np.ndarray, combined.Volumes]:
    """The scene rendered as its objects, then through the combined volume (and the choice)."""
    combined.use_objects(scene.root)
    objects = scene.render()
    volumes = combined.choose_volumes(scene.root)
    return objects, scene.render(), volumes


#: The overlapping cubes: label, edge (mm), centre (mm), look.
CUBES = (
    (1, 30, (-8.0, 0.0, 0.0), {"color_srgb": (1.0, 0.1, 0.1), "alpha": 0.08}),
    (2, 24, (8.0, 5.0, 6.0), {"color_srgb": (0.1, 0.9, 0.2), "alpha": 0.15, "clipped": False}),
    (3, 36, (0.0, -4.0, -6.0), {"color_srgb": (0.2, 0.3, 1.0), "alpha": 0.03}),
)
CLIP_Z = 2.0  # the clip plane's height: it keeps z <= 2 mm of the clipped cubes


def overlapping(scene: Scene) -> list:
    """Three overlapping cubes: red, green (exempt from clipping), blue and faint."""
    return [structure(scene, label, edge, centre, **look) for label, edge, centre, look in CUBES]


def interior(clipped: bool, margin: int = 2) -> np.ndarray:
    """The pixels (rows from the bottom) at least ``margin`` pixels from every cube's outline
    (and from the clip line where ``clipped``): the image's flat regions. On the outlines the
    objects' own render has its dotted seams, which the combined volume has not."""
    mm = -50.0 + 100.0 * (np.arange(48) + 0.5) / 48
    z, x = np.meshgrid(mm, mm, indexing="ij")
    code = np.zeros((48, 48), int)
    for n, (_, edge, (cx, _, cz), look) in enumerate(CUBES):
        inside = (abs(x - cx) <= edge / 2) & (abs(z - cz) <= edge / 2)
        if clipped and look.get("clipped", True):
            inside &= z <= CLIP_Z
        code |= inside.astype(int) << n
    flat = np.ones((48, 48), bool)
    padded = np.pad(code, margin, mode="edge")
    for dy in range(2 * margin + 1):
        for dx in range(2 * margin + 1):
            flat &= padded[dy : dy + 48, dx : dx + 48] == code
    return flat


def test_slab_transmittance_and_opaque_colour_are_exact(scene):
    """test_materials.py's slab through the combined volume: 40 mm at 0.05 / mm of red on
    white gives G = B = sRGB(0.95 ** 40); every edit rebuilds the grids (a new key)."""
    cube = structure(scene, 1, 40, color_srgb=(1.0, 0.0, 0.0), alpha=0.05, unit_distance_mm=1)
    structure(scene, 2, 4, (40.0, 0.0, 40.0), color_srgb=(0.0, 0.0, 1.0), alpha=0.5)
    volumes = combined.choose_volumes(scene.root)
    assert (volumes.combined, volumes.objects) == (2, 0) and volumes.built is not None
    assert not cube.visible_camera and cube.hide_render is False  # still "visible" to the UI
    r, g, b = centre(scene.render())
    expected = linear_to_srgb(0.95**40)
    assert (r, g, b) == pytest.approx((1.0, expected, expected), abs=TOL)
    key = combined.combined_object(scene.root)["lv_combined_key"]
    set_structure_look(cube, alpha=0.02)
    assert combined.choose_volumes(scene.root).built is not None
    assert combined.combined_object(scene.root)["lv_combined_key"] != key
    assert centre(scene.render())[1] == pytest.approx(linear_to_srgb(0.98**40), abs=TOL)
    scene.background((0.0, 0.0, 0.0))
    set_structure_look(cube, color_srgb=(0.2, 0.6, 0.9), alpha=1.0)
    combined.choose_volumes(scene.root)
    assert centre(scene.render()) == pytest.approx((0.2, 0.6, 0.9), abs=TOL)
    again = combined.choose_volumes(scene.root)  # nothing changed: nothing built
    assert again.built is None and again.combined == 2


@pytest.mark.parametrize("compositing", ["linear", "display"])
def test_overlaps_clip_and_exempt_render_as_the_objects_do(scene, compositing):
    from label_volumes.addon.scene import clip

    overlapping(scene)
    materials.set_compositing(scene.material, compositing)
    clip.add_clip_plane(scene.root, (0.0, 0.0, CLIP_Z), (0.0, 0.0, -1.0))
    objects, ours, volumes = both(scene)
    assert (volumes.combined, volumes.objects) == (3, 0)
    flat = interior(clipped=True)
    assert flat.sum() > 1000  # most of the image: every overlap and the background
    diff = np.abs(objects[..., :3] - ours[..., :3])[flat]
    assert diff.max() <= TOL, f"largest difference {255 * diff.max():.1f}/255"
    # the clip cuts the red cube above z = 2 mm, not the exempt green one (z up to 18 mm)
    # (rows from the bottom: z = -50 + 100 (row + 0.5) / 48 mm, x likewise by column)
    top_of_red = ours[28, 16, :3]  # x -15, z 10: red and blue, both clipped
    top_of_green = ours[30, 29, :3]  # x 12, z 14: green only, exempt
    assert top_of_red == pytest.approx((1.0, 1.0, 1.0), abs=TOL)
    assert top_of_green[1] > top_of_green[0] + 0.2


def test_traced_lit_shading_scatters_as_the_objects_do(scene):
    bpy = scene.bpy
    overlapping(scene)
    scene.background((0.05, 0.05, 0.05))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.pi / 2, 0.0, 0.3)
    scene.scene.collection.objects.link(sun)
    scene.scene.cycles.samples = 16
    materials.set_shading(scene.material, "lit-traced")
    objects, ours, _ = both(scene)
    assert combined.combined_object(scene.root).data.materials[0]["lv_shading"] == "lit-traced"
    for rows, cols in ((slice(14, 34), slice(8, 20)), (slice(10, 24), slice(26, 38))):
        a, b = objects[rows, cols, :3].mean(axis=(0, 1)), ours[rows, cols, :3].mean(axis=(0, 1))
        assert a.max() > 0.1  # lit, not black
        assert b == pytest.approx(a, abs=3 / 255)


def test_edge_emphasis_and_own_materials_fall_back_to_objects(scene):
    cubes = overlapping(scene)
    materials.set_edge_emphasis(scene.material, 0.5)
    objects, ours, volumes = both(scene)
    assert (volumes.combined, volumes.objects) == (0, 3)
    assert volumes.line() == (
        "volumes: 3 volume objects (edge emphasis needs each structure's own shader)"
    )
    assert all(c.visible_camera and c.visible_shadow for c in cubes)
    assert combined.combined_object(scene.root) is None  # never needed: never made
    assert np.array_equal(objects, ours)

    materials.set_edge_emphasis(scene.material, 0.0)
    assert combined.choose_volumes(scene.root).combined == 3
    materials.assign_material(cubes[2], materials.atlas_material("Own"))
    volumes = combined.choose_volumes(scene.root)
    assert (volumes.combined, volumes.objects) == (2, 1)
    assert volumes.line().startswith(
        "volumes: one combined volume of 2 structures, 1 as their own objects (a material"
    )
    assert cubes[2].visible_camera and not cubes[0].visible_camera
    combined.use_objects(scene.root)
    assert all(c.visible_camera and "lv_in_combined" not in c for c in cubes)
    assert combined.combined_object(scene.root).hide_render


def test_user_ray_flags_are_kept_and_given_back(scene):
    cubes = overlapping(scene)
    cubes[1].visible_shadow = False  # set by hand: that structure keeps its own object
    volumes = combined.choose_volumes(scene.root)
    assert (volumes.combined, volumes.objects) == (2, 1)
    assert "ray visibility of its own" in volumes.reason
    assert cubes[1].visible_camera and not cubes[1].visible_shadow
    cubes[1].visible_shadow = True
    assert combined.choose_volumes(scene.root).combined == 3
    combined.use_objects(scene.root)
    assert all(all(getattr(c, a) for a in combined.RAYS) for c in cubes)


def test_combined_material_snapshot(scene):
    from label_volumes.addon.scene.nodes import tree_snapshot

    overlapping(scene)
    combined.choose_volumes(scene.root)
    material = combined.combined_object(scene.root).data.materials[0]
    assert material.cycles.volume_interpolation == "LINEAR"
    check_snapshot("combined_material", tree_snapshot(material.node_tree))

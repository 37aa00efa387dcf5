"""Two atlases in one scene share one set of render settings (issue 17, item 14): they must serve
every visible atlas, whichever one the panel has chosen. A lit atlas needs the preset's lit
samples and denoising; before, with an emission atlas chosen, a lit atlas beside it rendered at
one sample undenoised, with no bounces (speckled).
"""

import numpy as np
import pytest

import helpers
from helpers import render_pixels as _render_pixels

addon = helpers.addon  # the shared fixtures (see helpers)

GAP_MM = 160.0  # the emission atlas sits this far along +x of the lit one


@pytest.fixture
def two_atlases(addon, tmp_path, sample_labels, sample_colors):
    """The sample twice, side by side: "lit" (lit shading) and "flat" (emission, chosen in
    the panel), a camera looking down on both, the draft preset at 96 x 64 px."""
    from label_volumes import api
    from label_volumes.addon.properties import groups as props
    from label_volumes.addon.scene import atlas as atlas_mod
    from label_volumes.addon.scene import camera

    bpy = addon
    atlases = {}
    for name in ("lit", "flat"):
        api.convert(sample_labels, tmp_path / name, colors=sample_colors)
        atlas = atlases[name] = atlas_mod.load_atlas(tmp_path / name, name=name)
        props.populate(atlas.root, atlas.manifest)
    atlases["flat"].root.location.x = GAP_MM * 0.001
    atlases["lit"].root.label_volumes.shading = "lit"
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 96, 64  # framed for that size
    lo, hi = atlases["lit"].bounds_mm()
    hi = [hi[0] + GAP_MM, hi[1], hi[2]]
    camera.frame_bounds_camera(scene, lo, hi, atlases["lit"].atlas_to_world,
                               direction=(0.0, 0.0, 1.0), view_up=(0.0, 1.0, 0.0),
                               margin=1.05)  # fmt: skip
    settings = scene.label_volumes
    settings.atlas = atlases["flat"].root
    settings.render_preset = "draft"
    settings.render_size = (96, 64)
    settings.background = (0.2, 0.2, 0.2)
    return atlases


def test_the_settings_serve_every_visible_atlas(two_atlases):
    import bpy

    from label_volumes.addon.render.job_scene import panel_render_settings
    from label_volumes.addon.scene import volume_material as materials

    scene = bpy.context.scene
    lit, flat = two_atlases["lit"].root, two_atlases["flat"].root
    assert panel_render_settings(scene, flat).lit is True  # the lit atlas beside it counts
    assert panel_render_settings(scene, None).lit is True
    for item in lit.label_volumes.structures:  # the lit atlas hidden: emission serves
        item.visible = False
    assert panel_render_settings(scene, flat).lit is False
    assert panel_render_settings(scene, lit).lit is False  # chosen, but nothing of it shows
    lit.label_volumes.structures[0].visible = True
    assert panel_render_settings(scene, flat).lit is True
    # compositing: the chosen atlas's where it shows, else the first visible atlas's
    materials.set_compositing(two_atlases["flat"].material, "display")
    assert panel_render_settings(scene, flat).compositing == "display"
    assert panel_render_settings(scene, lit).compositing == "linear"
    for item in lit.label_volumes.structures:
        item.visible = False
    assert panel_render_settings(scene, lit).compositing == "display"


@pytest.mark.render
def test_a_lit_atlas_beside_the_chosen_emission_one_renders_clean(two_atlases, tmp_path):
    import bpy

    from label_volumes.addon.plan.presets import PRESETS
    from label_volumes.addon.render.settings import APPLIED_PRESET_PROP
    from label_volumes.addon.scene import atlas as atlas_mod

    scene = bpy.context.scene
    pair = tmp_path / "pair.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(pair)) == {"FINISHED"}
    assert scene[APPLIED_PRESET_PROP] == "draft:lit"  # the settings used were the lit ones
    # fast lit: emission-absorption from the light grid, at emission's samples and bounces
    assert scene.cycles.samples == PRESETS["draft"].samples
    assert scene.cycles.max_bounces == 0
    assert any(o.type == "LIGHT" for o in scene.objects)  # a sun added: lit shading needs one
    both = _render_pixels(bpy, pair)[..., :3]

    atlas_mod.remove_atlas(two_atlases["flat"].folder)  # the lit atlas alone
    scene.label_volumes.atlas = two_atlases["lit"].root
    alone_path = tmp_path / "alone.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(alone_path)) == {"FINISHED"}
    alone = _render_pixels(bpy, alone_path)[..., :3]

    background = alone[0, 0]
    lit_area = np.abs(alone - background).sum(-1) > 0.05  # the lit atlas's silhouette
    lit_area[:, 48:] = False  # its half of the picture (the other atlas stood on the right)
    assert lit_area.sum() > 300
    # the same picture of it, pixel by pixel (before: 0.7, dark and speckled; now 0.01)
    assert np.abs(both - alone).sum(-1)[lit_area].mean() < 0.05
    assert both[lit_area].mean() == pytest.approx(alone[lit_area].mean(), rel=0.05)

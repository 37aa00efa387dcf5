"""The add-on in everyday use: what a new user does outside the panel (issue 9).

Deleting objects the usual Blender way, hiding them in the Outliner, importing a file again
with other options, copying a .blend to another folder, rendering in a file never saved. The
fixtures and helpers are the UI tests' (in helpers.py).
"""

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from test_clip import delete_like_a_user

from label_volumes.addon.scene.look import set_structure_look

import helpers
from helpers import FakeLayout
from helpers import render_pixels as _render_pixels
from helpers import structure_items as _items

addon = helpers.addon  # the fixtures, shared
loaded = helpers.loaded


def _shown_names(settings) -> set[str]:
    from label_volumes.addon.ui.panel import LABEL_VOLUMES_UL_structures

    ul = SimpleNamespace(filter_name="", bitflag_filter_item=1 << 30, use_filter_invert=False,
                         use_filter_sort_alpha=False)  # fmt: skip
    flags, _ = LABEL_VOLUMES_UL_structures.filter_items(ul, None, settings, "structures")
    return {it.name for it, f in zip(settings.structures, flags, strict=True) if f}


def test_a_structure_deleted_by_hand_leaves_the_list(loaded):
    import bpy

    from label_volumes.addon.properties import groups as properties
    from label_volumes.addon.scene import objects
    from label_volumes.addon.ui import panel
    from label_volumes.addon.ui.operators import render as operators_render

    settings = loaded.label_volumes
    victim = _items(loaded)[300].object
    delete_like_a_user(bpy, victim)
    assert "corpus_callosum" in bpy.data.objects  # still in bpy.data, parented to the root
    assert "corpus_callosum" not in _shown_names(settings)
    assert len(_shown_names(settings)) == 11
    assert 300 not in objects.structure_objects(loaded)
    bpy.ops.label_volumes.select_structures(action="ALL")
    assert not _items(loaded)[300].selected
    assert sum(it.selected for it in settings.structures) == 11
    properties.populate(loaded)  # e.g. reloading the settings: the deleted one is gone
    assert 300 not in _items(loaded) and len(settings.structures) == 11
    for cls in panel.classes[1:]:  # every panel still draws
        cls.draw(SimpleNamespace(layout=FakeLayout([])), bpy.context)
    assert operators_render.LABEL_VOLUMES_OT_export_vdb.poll(bpy.context)


def test_hiding_in_the_outliner_shows_in_the_list(loaded):

    item = _items(loaded)[2]
    obj = item.object
    obj.hide_render = True  # the Outliner's camera icon
    assert item.visible is False
    item.visible = True  # the list's eye writes the object
    assert obj.hide_render is False and obj.hide_viewport is False
    set_structure_look(obj, color_srgb=(0.1, 0.2, 0.3), alpha=0.7, clipped=False)
    assert tuple(item.color) == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)
    assert item.opacity == pytest.approx(0.7) and item.clipped is False


def test_reimporting_with_other_options_replaces_the_atlas(loaded, sample_labels, sample_colors):
    import bpy

    objects = len(bpy.data.objects)
    first = Path(loaded["lv_atlas"])
    assert bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors), smooth=0.0
    ) == {"FINISHED"}
    atlases = [c for c in bpy.data.collections if "lv_atlas" in c]
    assert [c.name for c in atlases] == ["sample_labels"]
    root = bpy.context.scene.label_volumes.atlas
    folder = Path(root["lv_atlas"])
    assert folder != first  # the smooth=0 conversion, in its own cache folder
    assert len(bpy.data.objects) == objects and len(bpy.data.volumes) == 12
    assert len(root.label_volumes.structures) == 12
    # every volume shows the new conversion, whose grids are hard-edged (0 or 1), not smoothed
    grid_files = {Path(bpy.path.abspath(v.filepath)) for v in bpy.data.volumes}
    assert {f.parent for f in grid_files} == {folder / "structures"}
    cc = next(f for f in grid_files if f.name.startswith("300_"))
    assert set(np.unique(helpers.dense(helpers.read_grids(cc)[0])[0])) == {0.0, 1.0}
    soft = helpers.dense(helpers.read_grids(first / "structures" / cc.name)[0])[0]
    assert ((soft > 0) & (soft < 1)).any()  # the first, default conversion was smoothed


def test_undoing_a_clip_deletion_brings_its_cut_back(loaded):
    import bpy

    from label_volumes.addon.scene import clip

    name = loaded.name
    bpy.ops.ed.undo_push(message="start")  # initialises undo in background mode
    bpy.ops.label_volumes.add_clip_plane("EXEC_DEFAULT", True)
    plane = clip.clip_objects(loaded)[0].name
    bpy.ops.object.delete("EXEC_DEFAULT", True)  # the new clip is the selected, active object
    root = bpy.data.objects[name]
    assert clip.clip_objects(root) == []
    assert clip.group_clips(clip.clip_group(root)) == []  # it cuts no more
    bpy.ops.ed.undo()
    root = bpy.data.objects[name]
    assert [o.name for o in clip.clip_objects(root)] == [plane]
    assert [o.name for o in clip.group_clips(clip.clip_group(root))] == [plane]


@pytest.mark.render
def test_a_blend_copied_elsewhere_finds_its_atlas_or_says_why(loaded, tmp_path):
    import bpy

    from label_volumes.addon.scene import objects
    from label_volumes.convert.errors import InputError

    scene = bpy.context.scene
    scene.label_volumes.render_size = (32, 32)
    scene.label_volumes.render_preset = "draft"
    scene.label_volumes.background = (0.0, 0.0, 0.0)
    project = tmp_path / "project"
    project.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "scene.blend"))
    first = tmp_path / "first.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(first)) == {"FINISHED"}
    before = _render_pixels(bpy, first)
    assert before[..., :3].max() > 0.2  # the atlas is in the picture

    copy = tmp_path / "elsewhere" / "deeper" / "scene.blend"
    copy.parent.mkdir(parents=True)
    shutil.copyfile(project / "scene.blend", copy)  # the atlas folder stays where it was
    bpy.ops.wm.open_mainfile(filepath=str(copy))
    second = tmp_path / "second.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(second)) == {"FINISHED"}
    assert np.abs(_render_pixels(bpy, second) - before).max() <= 1.0 / 255.0 + 1e-6

    root = bpy.context.scene.label_volumes.atlas
    folder = Path(root["lv_atlas"])
    folder.rename(folder.with_name("gone"))  # now the recorded atlas folder is gone too
    bpy.ops.wm.open_mainfile(filepath=str(copy))
    with pytest.raises(RuntimeError, match=r"grid files of atlas .* are missing .* is gone"):
        bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "third.png"))
    assert not (tmp_path / "third.png").exists()
    with pytest.raises(InputError, match=r"copy the atlas folder along with the \.blend"):
        objects.resolve_grid_paths(bpy.context.scene.label_volumes.atlas)


@pytest.mark.render
def test_cycles_settings_changed_before_the_first_render_stay(loaded, tmp_path):
    """Samples set after importing (64) became the preset's 1 at the first render."""
    import bpy

    scene = bpy.context.scene
    assert (scene.cycles.samples, scene.cycles.volume_step_rate) == (1, 2.0)  # final, at import
    scene.cycles.samples = 64
    scene.label_volumes.render_size = (16, 16)
    assert bpy.ops.label_volumes.render_still(filepath=str(tmp_path / "x.png")) == {"FINISHED"}
    assert scene.cycles.samples == 64


def test_render_still_into_a_file_names_the_file(loaded, tmp_path):
    """Rendering to garbage.mha/x.png said "[Errno 17] File exists: '.../garbage.mha'"."""
    import bpy

    (tmp_path / "garbage.mha").write_text("not a folder")
    dest = tmp_path / "garbage.mha" / "x.png"
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.render_still(filepath=str(dest))
    assert str(error.value) == (
        f"Error: cannot write the image {dest}: {tmp_path / 'garbage.mha'} is a file, "
        "not a folder\n"
    )
    assert (tmp_path / "garbage.mha").read_text() == "not a folder"


@pytest.mark.render
def test_render_in_an_unsaved_file_goes_to_the_temp_folder(loaded, tmp_path, monkeypatch, capfd):
    import tempfile

    import bpy

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # what gettempdir() returns
    scene = bpy.context.scene
    scene.label_volumes.render_size = (32, 32)
    scene.label_volumes.render_preset = "draft"
    assert scene.label_volumes.render_path == "//label_volumes.png" and not bpy.data.filepath
    assert bpy.ops.label_volumes.render_still() == {"FINISHED"}
    written = temp / "label_volumes.png"
    assert _render_pixels(bpy, written).shape == (32, 32, 4)
    assert f"rendered {written} (the .blend is not saved yet" in capfd.readouterr().out

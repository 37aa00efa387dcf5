"""Getting an atlas into Blender and back out of a .blend: the import operator (converting into
the cache, errors, the conversion job and its modal timer/Esc path, the cache cap), the load
operator, and saving and reopening (same pixels after reopening, atlas paths made relative).

The sample label field (data/) is converted into the test's own cache folder
($LABEL_VOLUMES_CACHE, see helpers.addon), so nothing outside tmp_path is touched.
"""

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import helpers
from helpers import render_pixels as _render_pixels
from helpers import structure_items as _items

addon = helpers.addon  # the shared fixtures (see helpers)
loaded = helpers.loaded


# --- import and load ------------------------------------------------------------------------


def test_import_converts_into_the_cache_and_fills_the_list(loaded, sample_labels, sample_colors):
    import bpy

    from label_volumes.convert import cache
    from label_volumes.convert.manifest import read_manifest

    root = loaded
    assert root is not None and root.type == "EMPTY"
    folder = Path(root["lv_atlas"])
    # The import operator converted into the cache folder that cached_conversion reuses.
    assert folder == cache.cache_folder(sample_labels, sample_colors).resolve()
    assert cache.cached_conversion(sample_labels, sample_colors).resolve() == folder
    manifest = read_manifest(folder)
    items = _items(root)
    assert list(items) == [s.label for s in manifest.structures]
    # names and colours as the colour table file says (label,name,R,G,B; row 0 the background)
    rows = [line.split(",") for line in sample_colors.read_text().splitlines()[1:]]
    table = {int(r[0]): (r[1], tuple(int(c) / 255 for c in r[2:5])) for r in rows}
    assert sorted(items) == sorted(table)
    for s in manifest.structures:
        item = items[s.label]
        assert item.name == s.name == table[s.label][0]
        assert tuple(item.color) == pytest.approx(table[s.label][1], abs=1e-6)
        assert item.object["lv_label"] == s.label and item.object.parent == root
        assert item.visible and item.clipped and not item.selected
        assert item.opacity == pytest.approx(0.25)
    assert bpy.context.scene.camera is not None  # a framing camera: ready to render
    # Importing again reuses the cache and replaces the atlas (one collection, not two).
    assert bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    ) == {"FINISHED"}
    assert sum(1 for c in bpy.data.collections if "lv_atlas" in c) == 1
    assert len(list((folder.parent).iterdir())) == 1
    # A smoothing set on the operator (a 32-bit float property) keys the cache like the library.
    bpy.ops.label_volumes.import_label_field(filepath=str(sample_labels), smooth=0.3)
    folder = Path(bpy.context.scene.label_volumes.atlas["lv_atlas"])
    assert cache.cached_conversion(sample_labels, smooth=0.3).resolve() == folder
    assert len(list((folder.parent).iterdir())) == 2


def test_import_errors_are_reported_and_leave_nothing(addon, tmp_path, sample_colors):
    bpy = addon
    cache = tmp_path / "cache"
    missing = tmp_path / "missing.mha"
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.import_label_field(filepath=str(missing))
    assert str(error.value) == f"Error: label field not found: {missing}\n"
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.import_label_field()
    assert str(error.value) == "Error: no label field given\n"
    bad = tmp_path / "bad.mha"
    bad.write_text("not a MetaImage\n")
    not_metaimage = rf"^Error: {re.escape(str(bad))}: not a MetaImage file \("
    with pytest.raises(RuntimeError, match=not_metaimage):
        bpy.ops.label_volumes.import_label_field(filepath=str(bad))
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.import_label_field(
            filepath=str(bad), color_table=str(tmp_path / "nope.txt")
        )
    assert str(error.value) == f"Error: colour table not found: {tmp_path / 'nope.txt'}\n"
    assert not cache.exists() or list(cache.iterdir()) == []  # no half-written cache
    assert len(bpy.data.objects) == 0 and len(bpy.data.volumes) == 0
    assert len(bpy.data.collections) == 0


def test_conversion_job_steps_and_cancel_leaves_no_cache(addon, tmp_path, sample_labels,
                                                         sample_colors):  # fmt: skip
    from label_volumes.addon.ui.operators import ConversionJob
    from label_volumes.convert.manifest import is_atlas_folder

    cache = tmp_path / "cache"
    job = ConversionJob(sample_labels, sample_colors)
    assert not job.finished and job.fraction == 0.0
    assert job.step() is False  # read the label field
    assert job.step() is False and job.done >= 1 and job.total == 12
    assert 0.0 < job.fraction < 1.0
    assert any(cache.iterdir())  # the partial folder exists ...
    job.cancel()  # ... Esc: the generator is closed
    assert job.finished and list(cache.iterdir()) == []
    assert not is_atlas_folder(job.folder)

    job = ConversionJob(sample_labels, sample_colors)
    steps = 0
    while not job.step():
        steps += 1
    assert steps == 13 and is_atlas_folder(job.folder)
    assert ConversionJob(sample_labels, sample_colors).finished  # cached: nothing to do
    assert [p.name for p in cache.iterdir()] == [job.folder.name]


def test_conversion_job_waits_for_another_process_converting_the_same_field(
    addon, tmp_path, sample_labels, sample_colors
):
    """While another process holds the cache folder's lock (the command line converting the
    same field), the panel's conversion waits, saying so; once the other has made the folder
    it is used as made (not converted again); once the lock is free it converts."""
    import shutil

    from label_volumes.addon.ui.operators import ConversionJob
    from label_volumes.convert.cache import ConversionLock
    from label_volumes.convert.manifest import is_atlas_folder

    job = ConversionJob(sample_labels, sample_colors)
    other = ConversionLock(job.folder)  # flock: another open file conflicts like a process
    assert other.acquire(wait=False)
    assert job.step() is False and job.step() is False and not job.finished
    assert job.what == "waiting for another process converting sample_labels.mha"
    assert not job.folder.exists()
    made = ConversionJob(sample_labels, sample_colors, smooth=0.9).run()  # another folder
    shutil.copytree(made, job.folder)  # what the other process converted
    (job.folder / "marker").write_text("theirs")
    other.release()
    assert job.step() is True and job.finished
    assert (job.folder / "marker").read_text() == "theirs"  # used, not converted again

    shutil.rmtree(job.folder)
    job = ConversionJob(sample_labels, sample_colors)
    assert other.acquire(wait=False)
    assert job.step() is False
    other.release()
    assert is_atlas_folder(job.run()) and not other.path.exists()


def test_import_label_field_marks_cache_use_and_applies_the_cap(
    addon, tmp_path, monkeypatch, sample_labels, sample_colors
):
    import json
    import os
    import time

    from label_volumes.convert import cache

    bpy = addon
    monkeypatch.setenv(cache.CAP_ENV, "0.000001")  # 1 kB: not even one atlas fits
    old = tmp_path / "cache" / "old"
    (old / "structures").mkdir(parents=True)
    (old / "structures" / "1_x.vdb").write_bytes(b"\0" * 10)
    (old / "atlas.json").write_text(json.dumps({"schema_version": 2, "source": {"path": "x"}}))
    bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    )
    made = cache.cache_folder(sample_labels, sample_colors)
    assert not old.exists()  # the cap, applied after the conversion ...
    assert [e.folder for e in cache.entries()] == [made]  # ... never to the folder just made
    stamp = time.time() - 10 * 24 * 3600
    os.utime(made, (stamp, stamp))
    bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    )
    assert made.stat().st_mtime > time.time() - 60  # a cache hit counts as a use


def test_load_atlas_operator(addon, tmp_path, sample_labels, sample_colors):
    from label_volumes.convert.pipeline import ConvertOptions, convert

    bpy = addon
    folder = tmp_path / "atlas"
    convert(sample_labels, folder, ConvertOptions(colors=sample_colors))
    assert bpy.ops.label_volumes.load_atlas(directory=str(folder)) == {"FINISHED"}
    root = bpy.context.scene.label_volumes.atlas
    assert root["lv_atlas"] == str(folder.resolve())
    assert len(root.label_volumes.structures) == 12
    with pytest.raises(RuntimeError, match="not a converted atlas folder"):
        bpy.ops.label_volumes.load_atlas(directory=str(tmp_path))
    assert sum(1 for c in bpy.data.collections if "lv_atlas" in c) == 1


def test_modal_import_steps_on_timer_and_esc_cancels(addon, tmp_path, sample_labels,
                                                     sample_colors):  # fmt: skip
    """The modal path (file browser -> timer steps) driven with stand-in context and events:
    headless Blender has no event loop to send timer events."""
    import bpy

    from label_volumes.addon.ui.operators import ConversionJob
    from label_volumes.addon.ui.operators.load import LABEL_VOLUMES_OT_import_label_field as Op

    status, progress, reports = [], [], []
    wm = SimpleNamespace(
        event_timer_remove=lambda timer: status.append("timer removed"),
        progress_update=progress.append,
        progress_end=lambda: status.append("progress ended"),
    )
    context = SimpleNamespace(
        window_manager=wm, workspace=SimpleNamespace(status_text_set=status.append),
        scene=bpy.context.scene,
    )  # fmt: skip
    timer = object()

    def operator():
        op = SimpleNamespace(_job=ConversionJob(sample_labels, sample_colors), _timer=timer,
                             report=lambda kind, text: reports.append((kind, text)))  # fmt: skip
        for name in ("_end", "_status", "_load"):
            setattr(op, name, getattr(Op, name).__get__(op))
        return op

    tick = SimpleNamespace(type="TIMER", timer=timer)
    op = operator()
    assert Op.modal(op, context, SimpleNamespace(type="MOUSEMOVE")) == {"PASS_THROUGH"}
    assert Op.modal(op, context, tick) == {"RUNNING_MODAL"}
    assert Op.modal(op, context, tick) == {"RUNNING_MODAL"}
    assert re.fullmatch(r"Label Volumes: converting sample_labels\.mha: .+ \(1/12\)   Esc: cancel",
                        status[-1]), status[-1]  # fmt: skip
    assert Op.modal(op, context, SimpleNamespace(type="ESC")) == {"CANCELLED"}
    assert status[-3:] == ["timer removed", "progress ended", None]
    assert reports[-1] == ({"WARNING"}, "conversion of sample_labels.mha cancelled")
    assert list((tmp_path / "cache").iterdir()) == []  # no half-written cache
    assert len(bpy.data.objects) == 0

    progress.clear()
    op = operator()
    for _ in range(100):
        result = Op.modal(op, context, tick)
        if result != {"RUNNING_MODAL"}:
            break
    assert result == {"FINISHED"}
    assert progress == sorted(progress) and progress[-1] <= 1000
    assert len(bpy.context.scene.label_volumes.atlas.label_volumes.structures) == 12


# --- render, save, reopen -------------------------------------------------------------------


@pytest.mark.render
def test_save_reopen_render_gives_the_same_pixels(loaded, tmp_path):
    import bpy

    scene = bpy.context.scene
    settings = loaded.label_volumes
    items = _items(loaded)
    settings.opacity = 0.5
    items[2].visible = False  # open the cortex
    items[300].color = (0.0, 0.3, 1.0)
    items[5].clipped = False
    settings.edge_emphasis = 0.3
    bpy.ops.label_volumes.add_clip_plane(normal=(0.0, 0.0, -1.0))
    bpy.ops.label_volumes.standard_view(view="left")
    scene.label_volumes.render_size = (48, 48)
    scene.label_volumes.render_preset = "draft"
    scene.label_volumes.background = (0.1, 0.1, 0.1)

    first = tmp_path / "first.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(first)) == {"FINISHED"}
    before = _render_pixels(bpy, first)
    assert before.shape == (48, 48, 4)
    assert np.ptp(before[..., :3]) > 0.2  # the atlas is in the picture

    project = tmp_path / "project"
    project.mkdir()
    blend = project / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))

    scene = bpy.context.scene
    root = scene.label_volumes.atlas
    assert root is not None
    for vol in bpy.data.volumes:
        assert vol.filepath.startswith("//"), vol.filepath  # relative to the .blend
    items = _items(root)
    assert not items[2].visible and not items[5].clipped
    assert tuple(items[300].color) == pytest.approx((0.0, 0.3, 1.0))
    assert root.label_volumes.edge_emphasis == pytest.approx(0.3)

    second = tmp_path / "second.png"
    scene.render.filepath = str(second)
    bpy.ops.render.render(write_still=True)  # plain Blender render of the reopened file
    third = tmp_path / "third.png"
    assert bpy.ops.label_volumes.render_still(filepath=str(third)) == {"FINISHED"}
    for path in (second, third):
        diff = np.abs(_render_pixels(bpy, path) - before).max()
        assert diff <= 1.0 / 255.0 + 1e-6, (path.name, diff)

    # An edit after reopening still updates the look (the callbacks are live), and shows.
    root.label_volumes.opacity = 0.9
    assert items[13].object["lv_alpha"] == pytest.approx(0.9)
    fourth = tmp_path / "fourth.png"
    bpy.ops.label_volumes.render_still(filepath=str(fourth))
    assert np.abs(_render_pixels(bpy, fourth) - before).max() > 0.1


def test_paths_become_relative_when_loading_into_a_saved_blend(addon, tmp_path, sample_labels,
                                                               sample_colors):  # fmt: skip
    from label_volumes.convert.pipeline import ConvertOptions, convert

    bpy = addon
    project = tmp_path / "project"
    folder = project / "atlas"
    convert(sample_labels, folder, ConvertOptions(colors=sample_colors))
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "a.blend"))
    bpy.ops.label_volumes.load_atlas(directory=str(folder))
    paths = {v.filepath for v in bpy.data.volumes}
    assert all(p.startswith("//atlas/structures/") for p in paths), paths
    bpy.ops.wm.save_mainfile()  # Ctrl+S: the atlas is in a.blend too
    # Save As into another folder: Blender rebases the relative paths.
    other = tmp_path / "elsewhere"
    other.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(other / "b.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(other / "b.blend"))
    for vol in bpy.data.volumes:
        assert vol.filepath.startswith("//../project/atlas/structures/"), vol.filepath
        vol.grids.load()
        assert vol.grids.is_loaded, vol.grids.error_message
    # The project moved as a whole (the recorded absolute folder is gone): the atlas folder is
    # found from the relative paths, and the views still work.
    from label_volumes.addon.scene.objects import atlas_folder

    moved = tmp_path / "moved"
    project.rename(moved)
    bpy.ops.wm.open_mainfile(filepath=str(moved / "a.blend"))
    root = bpy.context.scene.label_volumes.atlas
    assert atlas_folder(root) == (moved / "atlas").resolve()
    assert bpy.ops.label_volumes.standard_view(view="anterior") == {"FINISHED"}


def test_saving_makes_absolute_atlas_paths_relative(addon, tmp_path, sample_labels,
                                                    sample_colors):  # fmt: skip
    from label_volumes.addon.scene import atlas
    from label_volumes.convert.pipeline import ConvertOptions, convert

    bpy = addon
    folder = tmp_path / "atlas"
    convert(sample_labels, folder, ConvertOptions(colors=sample_colors))
    project = tmp_path / "project"
    project.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "scene.blend"))
    atlas.load_atlas(folder)  # a script's load: absolute paths, file already saved
    assert all(Path(v.filepath).is_absolute() for v in bpy.data.volumes)
    bpy.ops.wm.save_mainfile()  # same folder: Blender itself would remap nothing
    assert all(v.filepath.startswith("//../atlas/structures/") for v in bpy.data.volumes)
    bpy.ops.wm.open_mainfile(filepath=str(project / "scene.blend"))
    for vol in bpy.data.volumes:
        assert vol.filepath.startswith("//../atlas/structures/")
        vol.grids.load()
        assert vol.grids.is_loaded, vol.grids.error_message

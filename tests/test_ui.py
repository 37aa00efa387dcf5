"""The add-on UI on real data in background mode: operators, properties, panel, undo, save/reopen.

The sample label field (data/) is converted into the test's own cache folder
($LABEL_VOLUMES_CACHE), so nothing outside tmp_path is touched.

Undo headless (measured with the bpy 5.0.1 wheel): ``bpy.ops.ed.undo()`` refuses to run until
``bpy.ops.ed.undo_push()`` has initialised the undo system ("Undo disabled at startup in
background-mode"); after that, operators called as the UI calls them (``undo=True``:
``bpy.ops.x("EXEC_DEFAULT", True, ...)``) push an undo step, and undo/redo restore RNA
properties, custom properties and added objects alike. Plain ``bpy.ops.x()`` from a script
pushes no undo step (Blender's rule for scripts).
"""

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

ADDON_TYPES = (
    "LABEL_VOLUMES_UL_structures",
    "VIEW3D_PT_label_volumes",
    "VIEW3D_PT_label_volumes_structures",
    "VIEW3D_PT_label_volumes_look",
    "VIEW3D_PT_label_volumes_clip",
    "VIEW3D_PT_label_volumes_camera",
    "VIEW3D_PT_label_volumes_render",
    "LABEL_VOLUMES_OT_import_label_field",
    "LABEL_VOLUMES_OT_load_atlas",
    "LABEL_VOLUMES_OT_export_vdb",
)


@pytest.fixture
def addon(blender, tmp_path, monkeypatch):
    """The add-on registered in a fresh session, with a private atlas cache."""
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    label_volumes.register()
    yield blender
    label_volumes.unregister()


@pytest.fixture
def loaded(addon, sample_labels, sample_colors):
    """The sample imported through the operator; returns the atlas root."""
    bpy = addon
    result = bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    )
    assert result == {"FINISHED"}
    return bpy.context.scene.label_volumes.atlas


def _items(root):
    return {item.label: item for item in root.label_volumes.structures}


def _render_pixels(bpy, path: Path) -> np.ndarray:
    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        px = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(image)
    return px.reshape(h, w, 4)


# --- registration ---------------------------------------------------------------------------


def _registration_state(bpy):
    from label_volumes.addon import operators, panel, properties

    classes = properties.classes + operators.classes + panel.classes
    return (
        {cls.__name__ for cls in classes if cls.is_registered},
        {name for name in dir(bpy.types)
         if "label_volumes" in name.lower() or name.startswith("LabelVolumes")},
        hasattr(bpy.types.Object, "label_volumes"),
        hasattr(bpy.types.Scene, "label_volumes"),
        len(bpy.app.handlers.save_pre),
        set(dir(bpy.ops.label_volumes)),
    )  # fmt: skip


def test_register_unregister_twice_leaves_nothing_behind(blender):
    import label_volumes

    bpy = blender
    before = _registration_state(bpy)
    assert before[0] == set() and not before[2] and not before[3]
    for _ in range(2):
        label_volumes.register()
        registered, types, on_object, on_scene, handlers, ops = _registration_state(bpy)
        assert len(registered) == 24  # 24: Load Surfaces (issue 10)
        assert set(ADDON_TYPES) <= types
        assert {"import_label_field", "load_atlas", "export_vdb", "render_still"} <= ops
        assert on_object and on_scene and handlers == before[3] + 1
        assert hasattr(bpy.types, "LABEL_VOLUMES_OT_render_still")
        label_volumes.unregister()
        assert _registration_state(bpy) == before
    assert not hasattr(bpy.types, "LABEL_VOLUMES_OT_render_still")


def test_panels_live_in_the_sidebar_tab(addon):
    bpy = addon
    main = bpy.types.VIEW3D_PT_label_volumes
    assert (main.bl_space_type, main.bl_region_type, main.bl_category) == (
        "VIEW_3D", "UI", "Label Volumes",
    )  # fmt: skip
    for name in ADDON_TYPES[2:7]:
        panel = getattr(bpy.types, name)
        assert panel.bl_category == "Label Volumes"
        assert panel.bl_parent_id == "VIEW3D_PT_label_volumes"
    assert issubclass(bpy.types.LABEL_VOLUMES_UL_structures, bpy.types.UIList)


class FakeLayout:
    """Records what a panel draws; checks every property and operator it names exists."""

    def __init__(self, calls):
        self.calls = calls
        self.use_property_split = False
        self.ui_units_x = 0

    def _sub(self, *args, **kwargs):
        return FakeLayout(self.calls)

    row = column = box = split = grid_flow = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{data} has no property {name!r}"
        self.calls.append(("prop", name))

    def operator(self, idname, **kwargs):
        import bpy

        module, op = idname.split(".")
        assert op in dir(getattr(bpy.ops, module)), f"no operator {idname}"
        self.calls.append(("operator", idname))
        return SimpleNamespace()

    def label(self, **kwargs):
        self.calls.append(("label", kwargs.get("text", "")))

    def template_list(self, listtype, list_id, data, propname, active_data, active_prop, **kw):
        import bpy

        assert hasattr(bpy.types, listtype)
        assert propname in data.bl_rna.properties and active_prop in data.bl_rna.properties
        self.calls.append(("list", propname))


def test_panels_draw_existing_properties_and_operators(loaded):
    import bpy

    from label_volumes.addon import operators, panel

    bpy.ops.label_volumes.add_clip_plane()
    bpy.ops.label_volumes.add_clip_box()
    calls = []
    for cls in panel.classes[1:]:
        assert cls.poll(bpy.context) if hasattr(cls, "poll") else True
        cls.draw(SimpleNamespace(layout=FakeLayout(calls)), bpy.context)
    drawn = {name for kind, name in calls if kind == "operator"}
    assert drawn == {o.bl_idname for o in operators.classes}
    assert ("list", "structures") in calls
    for item in loaded.label_volumes.structures:
        panel.LABEL_VOLUMES_UL_structures.draw_item(
            None, bpy.context, FakeLayout(calls), None, item, 0, None, "", 0
        )
    props = {name for kind, name in calls if kind == "prop"}
    assert {"color", "opacity", "visible", "clipped", "selected", "edge_emphasis", "shading",
            "unit_distance", "render_preset", "atlas"} <= props  # fmt: skip


def test_render_panel_has_transparent_and_apply_preset(loaded):
    """The scene's ``transparent`` had no checkbox and ``apply_preset`` no button."""
    import bpy

    from label_volumes.addon.panel import VIEW3D_PT_label_volumes_render

    buttons = []

    class Recording(FakeLayout):
        def operator(self, idname, **kwargs):
            super().operator(idname, **kwargs)
            buttons.append(SimpleNamespace(idname=idname, text=kwargs.get("text")))
            return buttons[-1]

        def _sub(self, *args, **kwargs):
            return Recording(self.calls)

        row = column = box = split = grid_flow = _sub

    calls = []
    VIEW3D_PT_label_volumes_render.draw(SimpleNamespace(layout=Recording(calls)), bpy.context)
    assert ("prop", "transparent") in calls
    renders = [b for b in buttons if b.idname == "label_volumes.render_still"]
    assert [getattr(b, "apply_preset", False) for b in renders] == [False, True]
    assert renders[1].text == "Apply Preset and Render"


def test_structure_list_filters_by_name(loaded):
    from label_volumes.addon.panel import LABEL_VOLUMES_UL_structures

    settings = loaded.label_volumes
    ul = SimpleNamespace(
        filter_name="", bitflag_filter_item=1 << 30, use_filter_invert=False,
        use_filter_sort_alpha=False,
    )  # fmt: skip

    def shown():
        flags, order = LABEL_VOLUMES_UL_structures.filter_items(ul, None, settings, "structures")
        assert order == []
        return {it.name for it, f in zip(settings.structures, flags, strict=True) if f}

    assert len(shown()) == 12
    ul.filter_name = "ventricle"
    assert shown() == {"left_lateral_ventricle", "right_lateral_ventricle"}
    ul.use_filter_invert = True
    assert len(shown()) == 10
    ul.filter_name, ul.use_filter_invert = "", False
    settings.name_filter = "left_*"  # the atlas's own filter (also used by select all/none)
    assert shown() == {
        "left_cerebral_cortex", "left_white_matter", "left_lateral_ventricle",
        "left_caudate_nucleus",
    }  # fmt: skip
    settings.name_filter = "CAUDATE"  # substring, case-insensitive
    assert shown() == {"left_caudate_nucleus", "right_caudate_nucleus"}


# --- import and load ------------------------------------------------------------------------


def test_import_converts_into_the_cache_and_fills_the_list(loaded, sample_labels, sample_colors):
    import bpy

    from label_volumes.addon import atlas
    from label_volumes.convert.manifest import read_manifest

    root = loaded
    assert root is not None and root.type == "EMPTY"
    folder = Path(root["lv_atlas"])
    # The import operator converted into the cache folder that cached_conversion reuses.
    assert folder == atlas.cache_folder(sample_labels, sample_colors).resolve()
    assert atlas.cached_conversion(sample_labels, sample_colors).resolve() == folder
    manifest = read_manifest(folder)
    items = _items(root)
    assert list(items) == [s.label for s in manifest.structures]
    for s in manifest.structures:
        item = items[s.label]
        assert item.name == s.name
        assert tuple(item.color) == pytest.approx(s.color, abs=1e-6)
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
    assert atlas.cached_conversion(sample_labels, smooth=0.3).resolve() == folder
    assert len(list((folder.parent).iterdir())) == 2


def test_import_errors_are_reported_and_leave_nothing(addon, tmp_path, sample_colors):
    bpy = addon
    cache = tmp_path / "cache"
    with pytest.raises(RuntimeError, match="label field not found"):
        bpy.ops.label_volumes.import_label_field(filepath=str(tmp_path / "missing.mha"))
    with pytest.raises(RuntimeError, match="no label field given"):
        bpy.ops.label_volumes.import_label_field()
    bad = tmp_path / "bad.mha"
    bad.write_text("not a MetaImage\n")
    with pytest.raises(RuntimeError, match="Error: "):
        bpy.ops.label_volumes.import_label_field(filepath=str(bad))
    with pytest.raises(RuntimeError, match="colour table not found"):
        bpy.ops.label_volumes.import_label_field(
            filepath=str(bad), color_table=str(tmp_path / "nope.txt")
        )
    assert not cache.exists() or list(cache.iterdir()) == []  # no half-written cache
    assert len(bpy.data.objects) == 0 and len(bpy.data.volumes) == 0
    assert len(bpy.data.collections) == 0


def test_conversion_job_steps_and_cancel_leaves_no_cache(addon, tmp_path, sample_labels,
                                                         sample_colors):  # fmt: skip
    from label_volumes.addon.operators import ConversionJob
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


# --- property updates -----------------------------------------------------------------------


def test_property_updates_change_the_values_the_shader_reads(loaded):
    from label_volumes.addon import materials
    from label_volumes.addon.transfer import extinction_per_mm
    from label_volumes.convert.colors import srgb_to_linear

    root = loaded
    settings = root.label_volumes
    material = next(c for c in root.children if c.type == "VOLUME").data.materials[0]
    nodes_before = [(n.name, n.as_pointer()) for n in material.node_tree.nodes]
    item = _items(root)[13]
    obj = item.object

    item.color = (0.2, 0.4, 0.6)
    assert tuple(obj["lv_color_srgb"]) == pytest.approx((0.2, 0.4, 0.6), abs=1e-6)
    assert tuple(obj["lv_color"]) == pytest.approx(srgb_to_linear((0.2, 0.4, 0.6)), abs=1e-6)
    item.opacity = 0.6
    assert obj["lv_alpha"] == pytest.approx(0.6)
    assert obj["lv_extinction"] == pytest.approx(extinction_per_mm(0.6, 1.0))
    item.visible = False
    assert obj.hide_render and obj.hide_viewport
    item.visible = True
    assert not obj.hide_render
    item.clipped = False
    assert obj["lv_clipped"] == 0.0

    settings.unit_distance = 2.0
    for it in settings.structures:
        assert it.object["lv_unit_distance_mm"] == 2.0
        assert it.object["lv_extinction"] == pytest.approx(extinction_per_mm(it.opacity, 2.0))
    settings.opacity = 0.1
    for it in settings.structures:
        assert it.opacity == pytest.approx(0.1)
        assert it.object["lv_alpha"] == pytest.approx(0.1)
        assert it.object["lv_extinction"] == pytest.approx(extinction_per_mm(0.1, 2.0))
    assert obj["lv_clipped"] == 0.0  # atlas-wide opacity keeps per-structure toggles

    settings.shading = "lit"
    assert material.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 1.0
    assert materials.shading(material) == "lit"
    settings.edge_emphasis = 0.4
    assert material.node_tree.nodes[materials.EDGE_NODE].outputs[0].default_value == (
        pytest.approx(0.4)
    )
    settings.shading = "emission"
    assert material.node_tree.nodes[materials.LIT_NODE].outputs[0].default_value == 0.0
    # Nothing was rebuilt: the very same nodes.
    assert [(n.name, n.as_pointer()) for n in material.node_tree.nodes] == nodes_before


def test_select_all_none_invert_and_apply_opacity(loaded):
    import bpy

    settings = loaded.label_volumes
    settings.name_filter = "left_*"
    bpy.ops.label_volumes.select_structures(action="ALL")
    chosen = {it.name for it in settings.structures if it.selected}
    assert chosen == {it.name for it in settings.structures if it.name.startswith("left_")}
    settings.name_filter = ""
    bpy.ops.label_volumes.select_structures(action="INVERT")
    chosen = {it.name for it in settings.structures if it.selected}
    assert len(chosen) == 8 and not any(n.startswith("left_") for n in chosen)
    settings.selection_opacity = 0.05
    assert bpy.ops.label_volumes.apply_opacity_selected() == {"FINISHED"}
    for it in settings.structures:
        assert it.opacity == pytest.approx(0.05 if it.selected else 0.25)
        assert it.object["lv_alpha"] == pytest.approx(it.opacity)
    bpy.ops.label_volumes.apply_opacity_selected(opacity=0.5)
    assert {round(it.opacity, 6) for it in settings.structures if it.selected} == {0.5}
    bpy.ops.label_volumes.select_structures(action="NONE")
    assert not any(it.selected for it in settings.structures)
    with pytest.raises(RuntimeError, match="no structure is selected"):
        bpy.ops.label_volumes.apply_opacity_selected()


def test_undo_restores_operator_and_property_edits(loaded):
    import bpy

    name = loaded.name

    def state():
        root = bpy.data.objects[name]
        first = root.label_volumes.structures[0]
        clips = [c.name for c in root.children if "lv_clip_kind" in c]
        return round(first.opacity, 6), round(first.object["lv_alpha"], 6), clips

    bpy.ops.ed.undo_push(message="start")  # initialises undo in background mode
    start = state()
    bpy.ops.label_volumes.select_structures("EXEC_DEFAULT", True, action="ALL")
    bpy.ops.label_volumes.apply_opacity_selected("EXEC_DEFAULT", True, opacity=0.8)
    assert state()[:2] == (0.8, 0.8)
    bpy.ops.ed.undo()
    assert state() == start  # the property and the object's custom property both
    bpy.ops.ed.redo()
    assert state()[:2] == (0.8, 0.8)

    bpy.ops.label_volumes.add_clip_plane("EXEC_DEFAULT", True)
    assert len(state()[2]) == 1
    bpy.ops.ed.undo()
    assert state()[2] == []

    bpy.data.objects[name].label_volumes.opacity = 0.1  # a panel edit, then its undo push
    bpy.ops.ed.undo_push(message="Opacity")
    assert state()[:2] == (0.1, 0.1)
    bpy.ops.ed.undo()
    assert state()[:2] == (0.8, 0.8)

    for cls in (bpy.types.LABEL_VOLUMES_OT_apply_opacity_selected,
                bpy.types.LABEL_VOLUMES_OT_add_clip_plane,
                bpy.types.LABEL_VOLUMES_OT_import_label_field):  # fmt: skip
        assert "UNDO" in cls.bl_options


# --- clips, camera, export ------------------------------------------------------------------


def test_clip_operators(loaded):
    import bpy

    from label_volumes.addon import clip

    root = loaded
    assert bpy.ops.label_volumes.add_clip_plane(normal=(0.0, 0.0, 1.0)) == {"FINISHED"}
    assert bpy.ops.label_volumes.add_clip_box() == {"FINISHED"}
    bpy.ops.label_volumes.add_clip_box(min_mm=(-10, -10, 40), max_mm=(10, 10, 60), invert=True)
    clips = clip.clip_objects(root)
    assert [c["lv_clip_kind"] for c in clips] == ["box", "box", "plane"]
    box = clips[1]
    assert tuple(box.location) == pytest.approx((0.0, 0.0, 50.0)) and box["lv_clip_invert"]
    plane = clips[2]
    assert bpy.context.view_layer.objects.active == box
    bpy.ops.label_volumes.invert_clip(name=plane.name)
    assert plane["lv_clip_invert"] is True or plane["lv_clip_invert"] == 1
    bpy.ops.label_volumes.invert_clip(name=plane.name)
    assert not plane["lv_clip_invert"]
    bpy.ops.label_volumes.remove_clip(name=plane.name)
    assert len(clip.clip_objects(root)) == 2
    with pytest.raises(RuntimeError, match="is not a clip object"):
        bpy.ops.label_volumes.remove_clip(name=root.name)


def test_standard_views_follow_the_atlas_orientation(loaded):
    import bpy

    from label_volumes.addon.atlas import atlas_from_root

    atlas = atlas_from_root(loaded)
    assert atlas.manifest.space == "LPS"  # the sample: +x left, +y posterior
    lo, hi = atlas.bounds_mm()
    centre = np.add(lo, hi) / 2 * 0.001  # the root scales mm to m
    expected = {
        "left": (0, +1), "right": (0, -1), "posterior": (1, +1), "anterior": (1, -1),
        "superior": (2, +1), "inferior": (2, -1),
    }  # fmt: skip
    for view, (axis, sign) in expected.items():
        assert bpy.ops.label_volumes.standard_view(view=view) == {"FINISHED"}
        cam = bpy.context.scene.camera
        offset = np.array(cam.matrix_world.translation) - centre
        assert np.argmax(np.abs(offset)) == axis and np.sign(offset[axis]) == sign, view
    assert bpy.ops.label_volumes.frame_atlas() == {"FINISHED"}
    with pytest.raises(TypeError, match='enum "sideways" not found in'):
        bpy.ops.label_volumes.standard_view(view="sideways")


def test_export_vdb_writes_structures_and_combined(loaded, tmp_path):
    import bpy

    from label_volumes.addon.atlas import atlas_folder
    from label_volumes.convert.manifest import read_manifest
    from label_volumes.convert.vdb import openvdb

    src = atlas_folder(loaded)
    out = tmp_path / "export"
    assert bpy.ops.label_volumes.export_vdb(directory=str(out)) == {"FINISHED"}
    manifest = read_manifest(out)
    assert manifest.combined_file == "atlas.vdb"
    for s in manifest.structures:
        assert (out / s.file).read_bytes() == (src / s.file).read_bytes()
    grids, _meta = openvdb().readAll(str(out / "atlas.vdb"))
    assert sorted(g.name for g in grids) == sorted(s.name for s in manifest.structures)
    one = next(g for g in grids if g.name == "brainstem")
    assert (
        one.activeVoxelCount()
        == openvdb().read(str(src / manifest.structure(100).file), "density").activeVoxelCount()
    )
    assert json.loads((src / "atlas.json").read_text())["combined_file"] is None  # untouched
    with pytest.raises(RuntimeError, match="export folder is not empty"):
        bpy.ops.label_volumes.export_vdb(directory=str(out))
    assert bpy.ops.label_volumes.export_vdb(directory=str(out), overwrite=True) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="onto itself"):
        bpy.ops.label_volumes.export_vdb(directory=str(src))
    # A failure (a grid file gone) leaves no partial folder and no output.
    broken = tmp_path / "broken"
    shutil.copytree(src, broken)
    (broken / manifest.structures[3].file).unlink()
    from label_volumes.convert.errors import InputError
    from label_volumes.convert.export import export_atlas

    with pytest.raises(InputError, match="the atlas's grid file is missing"):
        export_atlas(broken, tmp_path / "export2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "cache", "export"]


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
    from label_volumes.addon.atlas import atlas_folder

    moved = tmp_path / "moved"
    project.rename(moved)
    bpy.ops.wm.open_mainfile(filepath=str(moved / "a.blend"))
    root = bpy.context.scene.label_volumes.atlas
    assert atlas_folder(root) == (moved / "atlas").resolve()
    assert bpy.ops.label_volumes.standard_view(view="anterior") == {"FINISHED"}


def test_saving_makes_absolute_atlas_paths_relative(addon, tmp_path, sample_labels,
                                                    sample_colors):  # fmt: skip
    from label_volumes.addon import atlas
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


def test_modal_import_steps_on_timer_and_esc_cancels(addon, tmp_path, sample_labels,
                                                     sample_colors):  # fmt: skip
    """The modal path (file browser -> timer steps) driven with stand-in context and events:
    headless Blender has no event loop to send timer events."""
    import bpy

    from label_volumes.addon.operators import ConversionJob
    from label_volumes.addon.operators_import import LABEL_VOLUMES_OT_import_label_field as Op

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
    assert "Esc: cancel" in status[-1] and "(1/12)" in status[-1]
    assert Op.modal(op, context, SimpleNamespace(type="ESC")) == {"CANCELLED"}
    assert status[-3:] == ["timer removed", "progress ended", None]
    assert reports[-1][0] == {"WARNING"} and "cancelled" in reports[-1][1]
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

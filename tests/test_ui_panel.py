"""The add-on's registration and its sidebar UI, drawn headless: the panels in the Label Volumes
tab, what they draw (every property and operator they name must exist, checked through
helpers.FakeLayout), the Render panel's buttons, and the structure list's name filter.
"""

from types import SimpleNamespace

import helpers
from helpers import FakeLayout

addon = helpers.addon  # the shared fixtures (see helpers)
loaded = helpers.loaded

ADDON_TYPES = (
    "LABEL_VOLUMES_UL_structures",
    "VIEW3D_PT_label_volumes",
    "VIEW3D_PT_label_volumes_structures",
    "VIEW3D_PT_label_volumes_look",
    "VIEW3D_PT_label_volumes_clip",
    "VIEW3D_PT_label_volumes_camera",
    "VIEW3D_PT_label_volumes_render",
    "VIEW3D_PT_label_volumes_figure",
    "LABEL_VOLUMES_OT_import_label_field",
    "LABEL_VOLUMES_OT_load_atlas",
    "LABEL_VOLUMES_OT_export_vdb",
)


# --- registration ---------------------------------------------------------------------------


#: The application handlers the add-on installs, one each (addon/properties/sync.py): paths made
#: relative before saving, clip objects followed through deletions, undo/redo and loading, the
#: atlas of a deleted root removed before the depsgraph evaluates, and the surfaces prepared
#: before rendering.
HANDLER_KINDS = (
    "save_pre", "depsgraph_update_pre", "depsgraph_update_post", "undo_post", "redo_post",
    "load_post", "render_pre",
)  # fmt: skip


def _registration_state(bpy):
    from label_volumes.addon.properties import groups as properties
    from label_volumes.addon.ui import operators, panel

    classes = properties.classes + operators.classes + panel.classes
    return (
        {cls.__name__ for cls in classes if cls.is_registered},
        {name for name in dir(bpy.types)
         if "label_volumes" in name.lower() or name.startswith("LabelVolumes")},
        hasattr(bpy.types.Object, "label_volumes"),
        hasattr(bpy.types.Scene, "label_volumes"),
        tuple(len(getattr(bpy.app.handlers, kind)) for kind in HANDLER_KINDS),
        set(dir(bpy.ops.label_volumes)),
    )  # fmt: skip


def test_register_unregister_twice_leaves_nothing_behind(blender):
    import label_volumes

    bpy = blender
    before = _registration_state(bpy)
    assert before[0] == set() and before[1] == set() and before[5] == set()
    assert not before[2] and not before[3]
    for _ in range(2):
        label_volumes.register()
        registered, types, on_object, on_scene, handlers, ops = _registration_state(bpy)
        # 24: Load Surfaces (issue 10); 25: Remove Atlas (17); 26-28 (issue 20): Load Points,
        # the Figure settings and their panel
        assert len(registered) == 28
        assert set(ADDON_TYPES) <= types
        assert {"import_label_field", "load_atlas", "export_vdb", "render_still"} <= ops
        assert on_object and on_scene
        assert handlers == tuple(n + 1 for n in before[4])  # one of each kind, not two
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
        assert panel.poll(bpy.context) is False, name  # no atlas loaded yet: hidden
    assert issubclass(bpy.types.LABEL_VOLUMES_UL_structures, bpy.types.UIList)
    calls = []
    main.draw(SimpleNamespace(layout=FakeLayout(calls)), bpy.context)
    assert ("label", "No atlas loaded") in calls


def test_panels_draw_existing_properties_and_operators(loaded):
    import bpy

    from label_volumes.addon.ui import operators, panel

    bpy.ops.label_volumes.add_clip_plane()
    bpy.ops.label_volumes.add_clip_box()
    calls = []
    main, *subpanels = panel.classes[1:]
    assert main is bpy.types.VIEW3D_PT_label_volumes and not hasattr(main, "poll")  # always shown
    assert [cls.__name__ for cls in subpanels] == list(ADDON_TYPES[2:8])
    for cls in panel.classes[1:]:
        if cls is not main:
            assert cls.poll(bpy.context) is True, cls.__name__  # an atlas is loaded: shown
        cls.draw(SimpleNamespace(layout=FakeLayout(calls)), bpy.context)
    assert ("label", "No atlas loaded") not in calls
    drawn = {name for kind, name in calls if kind == "operator"}
    assert drawn == {o.bl_idname for o in operators.classes}
    assert ("list", "structures") in calls
    for item in loaded.label_volumes.structures:
        panel.LABEL_VOLUMES_UL_structures.draw_item(
            None, bpy.context, FakeLayout(calls), None, item, 0, None, "", 0
        )
    props = {name for kind, name in calls if kind == "prop"}
    assert {"color", "opacity", "visible", "clipped", "selected", "edge_emphasis", "shading",
            "unit_distance", "render_preset", "atlas", "scale_bar", "legend", "axes",
            "svg"} <= props  # fmt: skip


def test_render_panel_has_transparent_and_apply_preset(loaded):
    """The scene's ``transparent`` had no checkbox and ``apply_preset`` no button."""
    import bpy

    from label_volumes.addon.ui.panel import VIEW3D_PT_label_volumes_render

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
    from label_volumes.addon.ui.panel import LABEL_VOLUMES_UL_structures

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

"""The 3D Viewport sidebar tab "Label Volumes": import, structure list, look, clips, views, render.

Panels only draw properties (see :mod:`..properties.groups`) and operator buttons (see
:mod:`.operators`); they change nothing themselves.
"""

from typing import Any, ClassVar

import bpy

from ..plan.views import STANDARD_VIEWS
from ..properties import groups as props
from ..properties.tree import item_label
from ..scene import clip

CATEGORY = "Label Volumes"


def filter_flags(items: Any, pattern: str, bitflag: int, invert: bool = False) -> list[int]:
    """UIList filter flags: ``bitflag`` for the items whose name (or acronym) matches
    ``pattern``."""
    flags = []
    for item in items:
        acronym = getattr(item, "acronym", "")
        shown = props.name_matches(item.name, pattern) or bool(
            acronym and pattern.strip() and props.name_matches(acronym, pattern)
        )
        flags.append(bitflag if shown != invert else 0)
    return flags


class LABEL_VOLUMES_UL_structures(bpy.types.UIList):
    """The atlas's structures: select, colour, name, opacity, visible, clipped."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        for _ in range(item.depth):  # the hierarchy's indent
            row.label(text="", icon="BLANK1")
        if item.has_children:
            row.prop(item, "expanded", text="", emboss=False,
                     icon="TRIA_DOWN" if item.expanded else "TRIA_RIGHT")  # fmt: skip
        elif item.depth > 0:  # a leaf of the tree: aligned with its expandable siblings
            row.label(text="", icon="BLANK1")
        if item.is_group:
            self._draw_group(row, item, index)
            return
        row.prop(item, "selected", text="")
        swatch = row.row()
        swatch.ui_units_x = 1.5
        swatch.prop(item, "color", text="")
        row.label(text=f"{item.name} ({item_label(item)})")
        row.prop(item, "opacity", text="", slider=True)
        row.prop(item, "visible", text="", icon="HIDE_OFF" if item.visible else "HIDE_ON",
                 emboss=False)  # fmt: skip
        row.prop(item, "clipped", text="", icon="MOD_BOOLEAN" if item.clipped else "CANCEL",
                 emboss=False)  # fmt: skip
        row.prop(item, "display", text="")  # volume, surface, both
        if item.display != "volume":
            row.prop(item, "surface_opacity", text="", slider=True)
        if item.has_children:
            self._subtree_buttons(row, index)

    @staticmethod
    def _draw_group(row: Any, item: Any, index: int) -> None:
        """A group (a parent without voxels): its name and the subtree buttons."""
        row.label(text=item.acronym or item.name, icon="OUTLINER_COLLECTION")
        LABEL_VOLUMES_UL_structures._subtree_buttons(row, index)

    @staticmethod
    def _subtree_buttons(row: Any, index: int) -> None:
        """Show, hide, give the Selected Opacity: the item and everything below it."""
        for action, icon in (("SHOW", "HIDE_OFF"), ("HIDE", "HIDE_ON"), ("OPACITY", "BRUSH_DATA")):
            op = row.operator("label_volumes.subtree_look", text="", icon=icon, emboss=False)
            op.index, op.action = index, action

    def filter_items(self, context, data, propname):
        """Show the structures matching both the list's own filter and the atlas's filter,
        leaving out those whose object the user deleted; in a hierarchy, the items below a
        collapsed one are hidden unless a filter is typed (matches show wherever they are)."""
        from ..properties.tree import hidden_by_collapse

        items = getattr(data, propname)
        own = filter_flags(items, self.filter_name, self.bitflag_filter_item,
                           self.use_filter_invert)  # fmt: skip
        shared = filter_flags(items, getattr(data, "name_filter", ""), self.bitflag_filter_item)
        present = {item.as_pointer() for item in props.present_items(data)}  # not deleted
        filtering = bool(self.filter_name.strip() or getattr(data, "name_filter", "").strip())
        collapsed = set() if filtering else hidden_by_collapse(items)
        flags = [
            a & b if (item.is_group or item.as_pointer() in present) and n not in collapsed else 0
            for n, (a, b, item) in enumerate(zip(own, shared, items, strict=True))
        ]
        order = []
        if self.use_filter_sort_alpha:
            order = bpy.types.UI_UL_list.sort_items_by_name(items, "name")
        return flags, order


class _SidebarPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = CATEGORY


class _AtlasSubPanel(_SidebarPanel):
    bl_parent_id = "VIEW3D_PT_label_volumes"

    @classmethod
    def poll(cls, context):
        return props.active_root(context) is not None


class VIEW3D_PT_label_volumes(_SidebarPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes"
    bl_label = "Label Volumes"

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        col.operator("label_volumes.import_label_field", icon="IMPORT")
        col.operator("label_volumes.load_atlas", icon="FILE_FOLDER")
        root = props.active_root(context)
        row = layout.row(align=True)
        row.prop(context.scene.label_volumes, "atlas")
        if root is not None:  # the atlas and everything of it, out of the file
            row.operator("label_volumes.remove_atlas", text="", icon="TRASH").name = root.name
        if root is None:
            layout.label(text="No atlas loaded", icon="INFO")
        elif context.scene.label_volumes.atlas is None:
            layout.label(text=f"Showing {root.name}", icon="EMPTY_AXIS")


class VIEW3D_PT_label_volumes_structures(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_structures"
    bl_label = "Structures"

    def draw(self, context):
        layout = self.layout
        settings = props.active_root(context).label_volumes
        layout.prop(settings, "name_filter", text="", icon="VIEWZOOM")
        layout.template_list(
            "LABEL_VOLUMES_UL_structures", "", settings, "structures", settings, "active_index",
            rows=6,
        )  # fmt: skip
        row = layout.row(align=True)
        for action, text in (("ALL", "All"), ("NONE", "None"), ("INVERT", "Invert")):
            row.operator("label_volumes.select_structures", text=text).action = action
        row = layout.row(align=True)
        row.prop(settings, "selection_opacity", slider=True)
        row.operator("label_volumes.apply_opacity_selected", text="Apply to Selected")
        row = layout.row(align=True)  # the active item and everything below it
        row.label(text="Active and below:")
        for action, text in (("SHOW", "Show"), ("HIDE", "Hide"), ("OPACITY", "Opacity")):
            row.operator("label_volumes.subtree_look", text=text).action = action


class VIEW3D_PT_label_volumes_look(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_look"
    bl_label = "Look"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = props.active_root(context).label_volumes
        layout.prop(settings, "opacity", slider=True)
        layout.prop(settings, "unit_distance", text="Unit Distance (mm)")
        layout.prop(settings, "shading", expand=True)
        layout.prop(settings, "edge_emphasis", slider=True)
        layout.prop(settings, "look", expand=True)  # volume, surface, both (issue 10)
        layout.prop(settings, "surface_opacity", slider=True)
        layout.operator("label_volumes.load_surfaces", icon="MESH_ICOSPHERE")
        layout.operator("label_volumes.load_points", icon="POINTCLOUD_DATA")  # your data


class VIEW3D_PT_label_volumes_clip(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_clip"
    bl_label = "Clipping"

    def draw(self, context):
        layout = self.layout
        root = props.active_root(context)
        row = layout.row(align=True)
        row.label(text="Plane")
        for text, normal in (("X", (1.0, 0.0, 0.0)), ("Y", (0.0, 1.0, 0.0)),
                             ("Z", (0.0, 0.0, 1.0))):  # fmt: skip
            row.operator("label_volumes.add_clip_plane", text=text).normal = normal
        layout.operator("label_volumes.add_clip_box", icon="CUBE")
        for obj in clip.clip_objects(root):
            row = layout.row(align=True)
            row.label(text=obj.name, icon="MESH_PLANE" if obj.type == "MESH" else "CUBE")
            inverted = bool(obj.get(clip.CLIP_INVERT_PROP, False))
            row.operator("label_volumes.invert_clip", text="Invert", depress=inverted,
                         icon="ARROW_LEFTRIGHT").name = obj.name  # fmt: skip
            row.operator("label_volumes.remove_clip", text="", icon="X").name = obj.name


class VIEW3D_PT_label_volumes_camera(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_camera"
    bl_label = "Camera"

    def draw(self, context):
        layout = self.layout
        layout.operator("label_volumes.frame_atlas", icon="VIEW_CAMERA")
        grid = layout.grid_flow(row_major=True, columns=2, align=True)
        for view in STANDARD_VIEWS:
            grid.operator("label_volumes.standard_view", text=view.capitalize()).view = view


class VIEW3D_PT_label_volumes_render(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_render"
    bl_label = "Render & Export"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.label_volumes
        col = layout.column()
        col.use_property_split = True
        col.prop(settings, "render_preset")
        col.prop(settings, "render_device")
        col.prop(settings, "render_size")
        col.prop(settings, "background")
        col.prop(settings, "transparent")
        col.prop(settings, "render_path")
        layout.operator("label_volumes.render_still", icon="RENDER_STILL")
        # Presets apply by themselves only to a new scene or a changed preset: ask for it here.
        again = layout.operator(
            "label_volumes.render_still", text="Apply Preset and Render", icon="PRESET"
        )
        again.apply_preset = True
        layout.operator("label_volumes.export_vdb", icon="EXPORT")


class VIEW3D_PT_label_volumes_figure(_AtlasSubPanel, bpy.types.Panel):
    bl_idname = "VIEW3D_PT_label_volumes_figure"
    bl_label = "Figure"
    bl_options: ClassVar[set[str]] = {"DEFAULT_CLOSED"}

    def draw(self, context):
        figure = context.scene.label_volumes.figure
        col = self.layout.column()
        col.use_property_split = True
        for toggle, details in (
            ("scale_bar", ("scale_bar_mm", "scale_bar_corner")),
            ("legend", ("legend_selector", "legend_corner")),
            ("axes", ("axes_corner",)),
        ):
            col.prop(figure, toggle)
            sub = col.column()
            sub.active = getattr(figure, toggle)
            for name in details:
                sub.prop(figure, name)
        col.prop(figure, "own_color")
        sub = col.column()
        sub.active = figure.own_color
        sub.prop(figure, "color")
        col.prop(figure, "svg")


classes = (
    LABEL_VOLUMES_UL_structures,
    VIEW3D_PT_label_volumes,
    VIEW3D_PT_label_volumes_structures,
    VIEW3D_PT_label_volumes_look,
    VIEW3D_PT_label_volumes_clip,
    VIEW3D_PT_label_volumes_camera,
    VIEW3D_PT_label_volumes_render,
    VIEW3D_PT_label_volumes_figure,
)

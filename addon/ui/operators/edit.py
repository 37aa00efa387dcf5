"""Editing operators: the structure list (select, apply opacity) and clip planes and boxes."""

from typing import Any

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    StringProperty,
)

from ....convert.errors import InputError
from ...plan import looks
from ...properties import groups as props
from ...scene import clip
from .common import UNDOABLE, Guarded, NeedsAtlas, bounds, root_or_error

# --- structure list -------------------------------------------------------------------------


class LABEL_VOLUMES_OT_select_structures(Guarded, NeedsAtlas, bpy.types.Operator):
    """Select all, none or invert the selection of the structures the name filter shows"""

    bl_idname = "label_volumes.select_structures"
    bl_label = "Select Structures"
    bl_options = UNDOABLE

    action: EnumProperty(
        name="Action",
        items=[
            ("ALL", "All", "Select every shown structure"),
            ("NONE", "None", "Deselect every shown structure"),
            ("INVERT", "Invert", "Invert the selection of the shown structures"),
        ],
        default="ALL",
    )

    def run(self, context: Any) -> set[str]:
        settings = root_or_error(context).label_volumes
        for item in props.present_items(settings):
            if props.name_matches(item.name, settings.name_filter):
                item.selected = {"ALL": True, "NONE": False}.get(self.action, not item.selected)
        return {"FINISHED"}


class LABEL_VOLUMES_OT_apply_opacity_selected(Guarded, NeedsAtlas, bpy.types.Operator):
    """Give the selected structures the "Selected Opacity" (or the opacity passed in)"""

    bl_idname = "label_volumes.apply_opacity_selected"
    bl_label = "Apply Opacity to Selected"
    bl_options = UNDOABLE

    opacity: FloatProperty(
        name="Opacity", min=0.0, max=props.MAX_ALPHA, default=looks.DEFAULT_ALPHA
    )

    def run(self, context: Any) -> set[str]:
        settings = root_or_error(context).label_volumes
        value = self.opacity if self.properties.is_property_set("opacity") else None
        value = settings.selection_opacity if value is None else value
        chosen = [item for item in props.present_items(settings) if item.selected]
        if not chosen:
            raise InputError("no structure is selected: tick structures in the list first")
        for item in chosen:
            item.opacity = value
        return {"FINISHED"}


class LABEL_VOLUMES_OT_subtree_look(Guarded, NeedsAtlas, bpy.types.Operator):
    """Show, hide or give the "Selected Opacity" to a structure and everything below it in the
    atlas's hierarchy, in one step"""

    bl_idname = "label_volumes.subtree_look"
    bl_label = "Apply to Subtree"
    bl_options = UNDOABLE

    index: IntProperty(
        name="Item", description="The list item heading the subtree (-1: the active item)",
        min=-1, default=-1,
    )  # fmt: skip
    action: EnumProperty(
        name="Action",
        items=[
            ("OPACITY", "Opacity", "Give the subtree the Selected Opacity"),
            ("SHOW", "Show", "Show every structure of the subtree"),
            ("HIDE", "Hide", "Hide every structure of the subtree"),
        ],
        default="OPACITY",
    )

    def run(self, context: Any) -> set[str]:
        from ...properties.tree import item_label, subtree_items

        settings = root_or_error(context).label_volumes
        index = settings.active_index if self.index < 0 else self.index
        if not 0 <= index < len(settings.structures):
            raise InputError(f"the structure list has no item {index}")
        head = settings.structures[index]
        chosen = subtree_items(props.present_items(settings), item_label(head))
        if not chosen:
            raise InputError(f"no structure lies below {head.name}")
        for item in chosen:
            if self.action == "OPACITY":
                item.opacity = settings.selection_opacity
            else:
                item.visible = self.action == "SHOW"
        return {"FINISHED"}


# --- clipping -------------------------------------------------------------------------------


class LABEL_VOLUMES_OT_add_clip_plane(Guarded, NeedsAtlas, bpy.types.Operator):
    """Add a clip plane through the atlas centre keeping the side its normal points into"""

    bl_idname = "label_volumes.add_clip_plane"
    bl_label = "Add Clip Plane"
    bl_options = UNDOABLE

    normal: FloatVectorProperty(name="Normal", size=3, default=(1.0, 0.0, 0.0))
    origin_mm: FloatVectorProperty(
        name="Origin", description="A point on the plane in atlas mm (default: the centre)",
        size=3, options={"SKIP_SAVE"},
    )  # fmt: skip
    invert: BoolProperty(name="Invert", description="Keep the other side", default=False)

    def run(self, context: Any) -> set[str]:
        import numpy as np

        root = root_or_error(context)
        lo, hi = bounds(root)
        origin = (
            tuple(self.origin_mm)
            if self.properties.is_property_set("origin_mm")
            else tuple((np.add(lo, hi) / 2).tolist())
        )
        size = 1.2 * float(np.linalg.norm(np.subtract(hi, lo)))
        obj = clip.add_clip_plane(root, origin, tuple(self.normal), invert=self.invert,
                                  size_mm=size)  # fmt: skip
        _select_only(context, obj)
        return {"FINISHED"}


class LABEL_VOLUMES_OT_add_clip_box(Guarded, NeedsAtlas, bpy.types.Operator):
    """Add a clip box (default: around the whole atlas) keeping its inside"""

    bl_idname = "label_volumes.add_clip_box"
    bl_label = "Add Clip Box"
    bl_options = UNDOABLE

    min_mm: FloatVectorProperty(name="Min", size=3, options={"SKIP_SAVE"})
    max_mm: FloatVectorProperty(name="Max", size=3, options={"SKIP_SAVE"})
    invert: BoolProperty(name="Invert", description="Keep the outside", default=False)

    def run(self, context: Any) -> set[str]:
        import numpy as np

        root = root_or_error(context)
        if self.properties.is_property_set("min_mm") and self.properties.is_property_set("max_mm"):
            lo, hi = tuple(self.min_mm), tuple(self.max_mm)
        else:
            lo, hi = bounds(root)
            pad = 0.05 * np.subtract(hi, lo)
            lo, hi = tuple((np.subtract(lo, pad)).tolist()), tuple((np.add(hi, pad)).tolist())
        obj = clip.add_clip_box(root, lo, hi, invert=self.invert)
        _select_only(context, obj)
        return {"FINISHED"}


def _select_only(context: Any, obj: Any) -> None:
    """Make the new clip the active, only selected object (to move it right away)."""
    view_layer = getattr(context, "view_layer", None)
    if view_layer is None:
        return
    view_layer.update()  # the view layer learns about objects added since its last sync
    if obj.name not in view_layer.objects:
        return
    for other in view_layer.objects:
        if other.select_get(view_layer=view_layer):
            other.select_set(False, view_layer=view_layer)
    obj.select_set(True, view_layer=view_layer)
    view_layer.objects.active = obj


def _clip_by_name(context: Any, name: str) -> Any:
    obj = bpy.data.objects.get(name) if name else getattr(context, "active_object", None)
    if not clip.is_clip(obj):
        raise InputError(f"{name or 'the active object'!r} is not a clip object")
    return obj


class LABEL_VOLUMES_OT_remove_clip(Guarded, bpy.types.Operator):
    """Remove a clip object (by name, default the active object)"""

    bl_idname = "label_volumes.remove_clip"
    bl_label = "Remove Clip"
    bl_options = UNDOABLE

    name: StringProperty(name="Clip", description="The clip object's name")

    def run(self, context: Any) -> set[str]:
        clip.remove_clip(_clip_by_name(context, self.name))
        return {"FINISHED"}


class LABEL_VOLUMES_OT_invert_clip(Guarded, bpy.types.Operator):
    """Flip which side a clip object keeps (by name, default the active object)"""

    bl_idname = "label_volumes.invert_clip"
    bl_label = "Invert Clip"
    bl_options = UNDOABLE

    name: StringProperty(name="Clip", description="The clip object's name")

    def run(self, context: Any) -> set[str]:
        obj = _clip_by_name(context, self.name)
        clip.set_clip_invert(obj, not bool(obj.get(clip.CLIP_INVERT_PROP, False)))
        return {"FINISHED"}


classes = (
    LABEL_VOLUMES_OT_select_structures,
    LABEL_VOLUMES_OT_apply_opacity_selected,
    LABEL_VOLUMES_OT_subtree_look,
    LABEL_VOLUMES_OT_add_clip_plane,
    LABEL_VOLUMES_OT_add_clip_box,
    LABEL_VOLUMES_OT_remove_clip,
    LABEL_VOLUMES_OT_invert_clip,
)

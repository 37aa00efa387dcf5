"""View operators: frame the atlas, look at it from an anatomical side."""

from typing import Any

import bpy
from bpy.props import EnumProperty

from ...plan import views
from ...scene import atlas as atlas_mod
from ...scene import camera, objects
from ...scene.build import place_camera
from .common import UNDOABLE, Guarded, NeedsAtlas, root_or_error, show_camera

VIEW_ITEMS = [
    (k, k.capitalize(), f"Look at the atlas from the {k} side") for k in views.STANDARD_VIEWS
]


# --- camera ---------------------------------------------------------------------------------


class LABEL_VOLUMES_OT_frame_atlas(Guarded, NeedsAtlas, bpy.types.Operator):
    """Place the camera on the seed's oblique view, framing what the render shows (hidden
    structures and what the clips cut away left out)"""

    bl_idname = "label_volumes.frame_atlas"
    bl_label = "Frame Atlas"
    bl_options = UNDOABLE

    def run(self, context: Any) -> set[str]:
        root = root_or_error(context)
        place_camera(context.scene, atlas_mod.atlas_from_root(root), None)
        show_camera(context)
        return {"FINISHED"}


class LABEL_VOLUMES_OT_standard_view(Guarded, NeedsAtlas, bpy.types.Operator):
    """Look at the atlas from one anatomical side (from the atlas's orientation)"""

    bl_idname = "label_volumes.standard_view"
    bl_label = "Standard View"
    bl_options = UNDOABLE

    view: EnumProperty(name="View", items=VIEW_ITEMS, default="anterior")

    def run(self, context: Any) -> set[str]:
        root = root_or_error(context)
        atlas = atlas_mod.atlas_from_root(root)
        lo, hi = atlas.bounds_mm()
        scene = context.scene
        r = scene.render
        aspect = (r.resolution_x * r.pixel_aspect_x) / (r.resolution_y * r.pixel_aspect_y)
        space = atlas.manifest.space
        cam = views.standard_view(self.view, lo, hi, space, aspect=aspect)
        camera.set_vtk_camera(scene, cam, objects.world_matrix(root), bounds_mm=(lo, hi))
        if space.strip().upper() not in ("RAS", "LPS"):
            self.report({"WARNING"}, "the atlas's orientation is unknown: views assume RAS")
        show_camera(context)
        return {"FINISHED"}


classes = (LABEL_VOLUMES_OT_frame_atlas, LABEL_VOLUMES_OT_standard_view)

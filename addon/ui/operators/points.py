"""Your data in the atlas: *Load Points* adds a point file's cells to the atlas as spheres."""

from typing import Any

import bpy
from bpy.props import FloatProperty, StringProperty

from ...plan.userdata.point_files import POINT_SUFFIXES
from ...scene.userdata.points import load_points
from .common import UNDOABLE, Guarded, NeedsAtlas, abspath, root_or_error


class LABEL_VOLUMES_OT_load_points(Guarded, NeedsAtlas, bpy.types.Operator):
    """Add the points of a CSV (x, y, z in atlas mm; optional group, color, radius columns)
    or NumPy .npy/.npz file to the atlas as spheres, coloured by group and clipped like the
    structures"""

    bl_idname = "label_volumes.load_points"
    bl_label = "Load Points"
    bl_options = UNDOABLE

    filepath: StringProperty(name="Points File", subtype="FILE_PATH")
    filter_glob: StringProperty(
        default=";".join(f"*{s}" for s in POINT_SUFFIXES), options={"HIDDEN"}
    )
    radius: FloatProperty(
        name="Radius (mm)",
        description="Radius of points without one of their own (0: 1/400 of the atlas's diagonal)",
        min=0.0,
        soft_max=10.0,
        default=0.0,
        precision=3,
    )

    def invoke(self, context: Any, event: Any) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def run(self, context: Any) -> set[str]:
        root = root_or_error(context)
        path = abspath(self.filepath, "points file")
        obj, layer = load_points(root, [path], self.radius or None)
        groups = len(layer.groups)
        self.report(
            {"INFO"},
            f"{len(layer):,} points in {groups} group{'s' * (groups != 1)} shown as "
            f"{obj.name!r} (from {len(layer.files)} file{'s' * (len(layer.files) != 1)})",
        )
        return {"FINISHED"}


classes = (LABEL_VOLUMES_OT_load_points,)

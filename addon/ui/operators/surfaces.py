"""Surface operators: load (or first make) the atlas's surface meshes, with a report."""

import time
from typing import Any

import bpy
from bpy.props import EnumProperty

from ...properties.surface import DISPLAY_ITEMS
from ...scene import surfaces
from .common import UNDOABLE, Guarded, NeedsAtlas, root_or_error


class LABEL_VOLUMES_OT_load_surfaces(Guarded, NeedsAtlas, bpy.types.Operator):
    """Load the surface meshes of every structure (made from the label field, into the atlas
    folder or the cache, where the atlas has none) and show every structure as chosen"""

    bl_idname = "label_volumes.load_surfaces"
    bl_label = "Load Surfaces"
    bl_options = UNDOABLE

    look: EnumProperty(name="Show", items=DISPLAY_ITEMS, default="surface")

    def run(self, context: Any) -> set[str]:
        root = root_or_error(context)
        lines: list[str] = []
        start = time.perf_counter()
        made = surfaces.ensure_surfaces(
            root, labels=surfaces.structure_labels(root), say=lines.append
        )
        for line in lines:
            self.report({"INFO"}, line)
        root.label_volumes.look = self.look  # every structure; the meshes are there now
        self.report(
            {"INFO"},
            f"{len(made)} surfaces loaded in {time.perf_counter() - start:.1f} s; every "
            f"structure shows its {self.look}",
        )
        return {"FINISHED"}


classes = (LABEL_VOLUMES_OT_load_surfaces,)

"""Render and export operators: a still with the panel's settings, the atlas as VDB files."""

from typing import Any

import bpy
from bpy.props import BoolProperty, StringProperty

from ...plan.output_paths import check_writable
from ...properties import groups as props
from ...render.settings import preset_pending
from ...render.still import render_still
from ...scene import objects
from ...scene.atlas import atlas_from_root
from ...scene.build import place_camera
from ...scene.combined.parking import members_parked
from ...scene.export import export_root
from .common import (
    REGISTER_ONLY,
    Guarded,
    NeedsAtlas,
    abspath,
    render_output_path,
    root_or_error,
)

# --- render and export ----------------------------------------------------------------------


class LABEL_VOLUMES_OT_render_still(Guarded, bpy.types.Operator):
    """Render a still with the panel's preset, size and background to the output path"""

    bl_idname = "label_volumes.render_still"
    bl_label = "Render Still"
    bl_options = REGISTER_ONLY

    filepath: StringProperty(
        name="Output", description="The image (default: the panel's output path)",
        subtype="FILE_PATH", options={"SKIP_SAVE"},
    )  # fmt: skip
    apply_preset: BoolProperty(
        name="Apply Preset",
        description="Set the preset's Cycles settings again (otherwise they are set only in a "
        "new scene or after the preset or shading changed, and your own changes are kept)",
        default=False,
        options={"SKIP_SAVE"},
    )

    def run(self, context: Any) -> set[str]:
        from ...render.job_scene import (
            combined_volumes,
            panel_overlays,
            panel_render_settings,
            prepare_render,
        )

        scene = context.scene
        settings = scene.label_volumes
        path, note = render_output_path(self.filepath or settings.render_path)
        objects.resolve_scene_grid_paths(scene)  # a copied .blend: re-point or refuse
        root = props.active_root(context)
        wanted = panel_render_settings(scene, root)
        apply = self.apply_preset or preset_pending(scene, wanted)
        prepare_render(scene, wanted, apply_preset=apply, keep_world=True)
        if scene.camera is None and root is not None:
            place_camera(scene, atlas_from_root(root), None)  # framing what the render shows
        check_writable(path, "image")  # a file where a folder should be, named as such
        overlays = panel_overlays(scene, root, path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with combined_volumes(scene, settings=wanted, apply_preset=apply), members_parked(scene):
            finish = None if overlays is None else overlays.burn
            written = render_still(scene, path, finish=finish)
        if overlays is not None:
            overlays.write_svg(written, wanted.size)
        self.report({"INFO"}, f"rendered {written}{note}")
        return {"FINISHED"}


class LABEL_VOLUMES_OT_export_vdb(Guarded, NeedsAtlas, bpy.types.Operator):
    """Write the atlas's per-structure VDBs, the combined atlas.vdb and atlas.json to a folder:
    as converted (original colours, every structure) unless Edited Look is on"""

    bl_idname = "label_volumes.export_vdb"
    bl_label = "Export VDB"
    bl_options = REGISTER_ONLY

    directory: StringProperty(name="Folder", subtype="DIR_PATH")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})
    overwrite: BoolProperty(
        name="Overwrite", description="Replace a folder that is not empty", default=False
    )
    edited_look: BoolProperty(
        name="Edited Look",
        description="Off: the atlas as converted: the colour table's colours and every "
        "structure, hidden ones too. On: the colours as edited here, hidden structures left "
        "out, and each structure's opacity, unit distance and colour in its grid's metadata",
        default=False,
    )

    def invoke(self, context: Any, event: Any) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def run(self, context: Any) -> set[str]:
        root = root_or_error(context)
        out = export_root(
            root,
            abspath(self.directory, "export folder"),
            overwrite=self.overwrite,
            edited_look=self.edited_look,
        )
        look = "with the edited look" if self.edited_look else "as converted"
        self.report({"INFO"}, f"exported the atlas {look} to {out}")
        return {"FINISHED"}


classes = (LABEL_VOLUMES_OT_render_still, LABEL_VOLUMES_OT_export_vdb)

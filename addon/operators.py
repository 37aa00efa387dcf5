"""Operators: thin, scriptable wrappers that read properties and call the library functions.

Every operator turns domain errors (bad input, missing folders, failed renders) into
``self.report({'ERROR'}, message)`` and returns ``{'CANCELLED'}``; called from a script that
surfaces as ``RuntimeError: Error: message``. Operators that change data have ``UNDO``.

Two plain (bpy-free) helpers live here too, used by the import and export operators:
:class:`ConversionJob` (a cancellable conversion into the atlas cache, stepped by a modal timer)
and :func:`export_atlas` (per-structure VDBs + combined ``atlas.vdb`` into a folder, atomic).
"""

import os
from pathlib import Path
from typing import Any

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, StringProperty

from ..convert.errors import InputError, LabelVolumesError
from ..convert.export import export_atlas
from ..convert.manifest import (
    is_atlas_folder,
)
from ..convert.readers import file_browser_glob
from ..convert.smoothing import DEFAULT_SMOOTH
from . import atlas as atlas_mod
from . import camera, clip
from . import properties as props
from .render_settings import RenderError, configure_render, render_still

UNDOABLE = {"REGISTER", "UNDO"}  # operators that change data
REGISTER_ONLY = {"REGISTER"}  # renders and exports: nothing in the .blend to undo
ERRORS = (LabelVolumesError, RenderError, ValueError, OSError)
LABEL_FIELD_GLOB = file_browser_glob()  # from the readers' table of formats
COLOR_TABLE_GLOB = "*.txt;*.ctbl;*.csv;*.lut"
VIEW_ITEMS = [
    (k, k.capitalize(), f"Look at the atlas from the {k} side") for k in camera.STANDARD_VIEWS
]


# --- plain helpers --------------------------------------------------------------------------


class ConversionJob:
    """A label field converted into the cache step by step; :meth:`cancel` leaves nothing.

    ``step()`` converts one more structure and returns True once the conversion is complete
    (at once when the cache already holds it). Errors propagate from ``step()``; the
    converter has then already removed what it wrote.
    """

    def __init__(self, source: Path, colors: Path | None = None, smooth: float | None = None):
        from ..convert.pipeline import ConvertOptions, iter_convert

        self.source = Path(source)
        self.colors = Path(colors) if colors else None
        self.smooth = DEFAULT_SMOOTH if smooth is None else float(smooth)
        self.folder = atlas_mod.cache_folder(self.source, self.colors, self.smooth)
        self.name = atlas_mod.stem(self.source)
        self.done, self.total, self.what = 0, 0, f"reading {self.source.name}"
        self._steps = None
        if not is_atlas_folder(self.folder):
            options = ConvertOptions(colors=self.colors, smooth=self.smooth, force=True)
            self._steps = iter_convert(self.source, self.folder, options)

    @property
    def finished(self) -> bool:
        return self._steps is None

    @property
    def fraction(self) -> float:
        return 1.0 if self.finished else self.done / max(self.total, 1)

    def step(self) -> bool:
        if self._steps is None:
            return True
        try:
            self.done, self.total, self.what = next(self._steps)
        except StopIteration:
            self._steps = None
            return True
        except BaseException:
            self._steps = None
            raise
        return False

    def run(self) -> Path:
        """Convert to completion; returns the atlas folder."""
        while not self.step():
            pass
        return self.folder

    def cancel(self) -> None:
        """Stop converting: the converter removes everything it wrote."""
        if self._steps is not None:
            self._steps.close()
            self._steps = None


def _abspath(path: str, what: str) -> Path:
    """A path from a property as an absolute path; `//` needs a saved .blend."""
    if not path:
        raise InputError(f"no {what} given")
    if path.startswith("//") and not bpy.data.filepath:
        raise InputError(
            f"the {what} {path!r} is relative to the .blend, which is not saved yet: "
            "save the file or choose an absolute path"
        )
    return Path(bpy.path.abspath(path)).expanduser()


def after_load(context: Any, atlas: atlas_mod.Atlas) -> None:
    """Fill the new atlas's settings in, make it the panel's atlas, give the scene a camera."""
    props.populate(atlas.root, atlas.manifest)
    scene = context.scene
    scene.label_volumes.atlas = atlas.root
    if bpy.data.filepath:
        props.make_paths_relative(os.path.dirname(bpy.data.filepath))
    if scene.camera is None:
        lo, hi = atlas.bounds_mm()
        camera.frame_bounds_camera(scene, lo, hi, atlas.atlas_to_world)


def _root_or_error(context: Any) -> Any:
    root = props.active_root(context)
    if root is None:
        raise InputError("no atlas loaded: import a label field or load an atlas folder first")
    return root


def _show_camera(context: Any) -> None:
    """Look through the scene camera where the operator runs in a 3D viewport."""
    space = getattr(context, "space_data", None)
    if space is not None and getattr(space, "type", "") == "VIEW_3D" and space.region_3d:
        space.region_3d.view_perspective = "CAMERA"


class _Guarded:
    """``execute`` runs ``run`` and reports domain errors instead of raising them."""

    def run(self, context: Any) -> set[str]:  # pragma: no cover - overridden
        raise NotImplementedError

    def execute(self, context: Any) -> set[str]:
        try:
            return self.run(context)
        except ERRORS as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}


class _NeedsAtlas:
    @classmethod
    def poll(cls, context: Any) -> bool:
        return props.active_root(context) is not None


# --- loading --------------------------------------------------------------------------------


class LABEL_VOLUMES_OT_import_label_field(_Guarded, bpy.types.Operator):
    """Convert a label field into per-structure volumes (cached) and load it as an atlas"""

    bl_idname = "label_volumes.import_label_field"
    bl_label = "Import Label Field"
    bl_options = UNDOABLE

    filepath: StringProperty(name="Label Field", subtype="FILE_PATH")
    filter_glob: StringProperty(default=LABEL_FIELD_GLOB, options={"HIDDEN"})
    color_table: StringProperty(
        name="Colour Table",
        description="Optional colour table (index,name,R,G,B lines or Slicer's format)",
        subtype="FILE_PATH",
    )
    smooth: FloatProperty(
        name="Smoothing",
        description="Anti-aliasing sigma in voxels, 0 for hard edges",
        min=0.0,
        soft_max=3.0,
        default=DEFAULT_SMOOTH,
    )
    modal: BoolProperty(
        name="Modal",
        description="Convert in steps with progress and Esc to cancel (set by the file browser)",
        default=False,
        options={"HIDDEN", "SKIP_SAVE"},
    )

    _job = None  # the ConversionJob of a modal run
    _timer = None

    def draw(self, context: Any) -> None:
        layout = self.layout
        layout.prop(self, "color_table")
        layout.prop(self, "smooth")

    def invoke(self, context: Any, event: Any) -> set[str]:
        self.modal = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def _job_from_props(self) -> ConversionJob:
        source = _abspath(self.filepath, "label field")
        colors = _abspath(self.color_table, "colour table") if self.color_table else None
        # The property is a 32-bit float: 0.6 reads back as 0.6000000238..., which would give
        # another cache key than the converter's 0.6. Six significant digits undo that.
        smooth = float(f"{self.smooth:.6g}") if self.properties.is_property_set("smooth") else None
        return ConversionJob(source, colors, smooth)

    def run(self, context: Any) -> set[str]:
        job = self._job_from_props()
        interactive = self.modal and context.window is not None and not bpy.app.background
        if job.finished or not interactive:
            job.run()
            return self._load(context, job)
        self._job = job
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def _load(self, context: Any, job: ConversionJob) -> set[str]:
        atlas = atlas_mod.load_atlas(job.folder, scene=context.scene, name=job.name)
        after_load(context, atlas)
        self.report({"INFO"}, f"loaded {len(atlas.structures)} structures from {job.source.name}")
        return {"FINISHED"}

    def _status(self, context: Any) -> None:
        job = self._job
        text = f"Label Volumes: converting {job.source.name}: {job.what}"
        if job.total:
            text += f" ({job.done}/{job.total})"
        context.workspace.status_text_set(text + "   Esc: cancel")
        context.window_manager.progress_update(int(1000 * job.fraction))

    def _end(self, context: Any) -> None:
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context: Any, event: Any) -> set[str]:
        job = self._job
        if event.type == "ESC":
            job.cancel()
            self._end(context)
            self.report({"WARNING"}, f"conversion of {job.source.name} cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER" or event.timer is not self._timer:
            return {"PASS_THROUGH"}
        try:
            if not job.step():
                self._status(context)
                return {"RUNNING_MODAL"}
            self._end(context)
            return self._load(context, job)
        except ERRORS as exc:
            job.cancel()
            self._end(context)
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}

    def cancel(self, context: Any) -> None:
        """Blender ends the operator (file closed, window gone): stop converting."""
        if self._job is not None:
            self._job.cancel()
            self._end(context)


class LABEL_VOLUMES_OT_load_atlas(_Guarded, bpy.types.Operator):
    """Load an already converted atlas folder (atlas.json + structures/)"""

    bl_idname = "label_volumes.load_atlas"
    bl_label = "Load Atlas Folder"
    bl_options = UNDOABLE

    directory: StringProperty(name="Atlas Folder", subtype="DIR_PATH")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})

    def invoke(self, context: Any, event: Any) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def run(self, context: Any) -> set[str]:
        folder = _abspath(self.directory, "atlas folder")
        atlas = atlas_mod.load_atlas(folder, scene=context.scene)
        after_load(context, atlas)
        self.report({"INFO"}, f"loaded {len(atlas.structures)} structures from {folder}")
        return {"FINISHED"}


# --- structure list -------------------------------------------------------------------------


class LABEL_VOLUMES_OT_select_structures(_Guarded, _NeedsAtlas, bpy.types.Operator):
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
        settings = _root_or_error(context).label_volumes
        for item in settings.structures:
            if props.name_matches(item.name, settings.name_filter):
                item.selected = {"ALL": True, "NONE": False}.get(self.action, not item.selected)
        return {"FINISHED"}


class LABEL_VOLUMES_OT_apply_opacity_selected(_Guarded, _NeedsAtlas, bpy.types.Operator):
    """Give the selected structures the "Selected Opacity" (or the opacity passed in)"""

    bl_idname = "label_volumes.apply_opacity_selected"
    bl_label = "Apply Opacity to Selected"
    bl_options = UNDOABLE

    opacity: FloatProperty(name="Opacity", min=0.0, max=props.MAX_ALPHA, default=0.25)

    def run(self, context: Any) -> set[str]:
        settings = _root_or_error(context).label_volumes
        value = self.opacity if self.properties.is_property_set("opacity") else None
        value = settings.selection_opacity if value is None else value
        chosen = [item for item in settings.structures if item.selected]
        if not chosen:
            raise InputError("no structure is selected: tick structures in the list first")
        for item in chosen:
            item.opacity = value
        return {"FINISHED"}


# --- clipping -------------------------------------------------------------------------------


def _bounds(root: Any) -> tuple[list[float], list[float]]:
    return atlas_mod.atlas_from_root(root).bounds_mm()


class LABEL_VOLUMES_OT_add_clip_plane(_Guarded, _NeedsAtlas, bpy.types.Operator):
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

        root = _root_or_error(context)
        lo, hi = _bounds(root)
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


class LABEL_VOLUMES_OT_add_clip_box(_Guarded, _NeedsAtlas, bpy.types.Operator):
    """Add a clip box (default: around the whole atlas) keeping its inside"""

    bl_idname = "label_volumes.add_clip_box"
    bl_label = "Add Clip Box"
    bl_options = UNDOABLE

    min_mm: FloatVectorProperty(name="Min", size=3, options={"SKIP_SAVE"})
    max_mm: FloatVectorProperty(name="Max", size=3, options={"SKIP_SAVE"})
    invert: BoolProperty(name="Invert", description="Keep the outside", default=False)

    def run(self, context: Any) -> set[str]:
        import numpy as np

        root = _root_or_error(context)
        if self.properties.is_property_set("min_mm") and self.properties.is_property_set("max_mm"):
            lo, hi = tuple(self.min_mm), tuple(self.max_mm)
        else:
            lo, hi = _bounds(root)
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


class LABEL_VOLUMES_OT_remove_clip(_Guarded, bpy.types.Operator):
    """Remove a clip object (by name, default the active object)"""

    bl_idname = "label_volumes.remove_clip"
    bl_label = "Remove Clip"
    bl_options = UNDOABLE

    name: StringProperty(name="Clip", description="The clip object's name")

    def run(self, context: Any) -> set[str]:
        clip.remove_clip(_clip_by_name(context, self.name))
        return {"FINISHED"}


class LABEL_VOLUMES_OT_invert_clip(_Guarded, bpy.types.Operator):
    """Flip which side a clip object keeps (by name, default the active object)"""

    bl_idname = "label_volumes.invert_clip"
    bl_label = "Invert Clip"
    bl_options = UNDOABLE

    name: StringProperty(name="Clip", description="The clip object's name")

    def run(self, context: Any) -> set[str]:
        obj = _clip_by_name(context, self.name)
        clip.set_clip_invert(obj, not bool(obj.get(clip.CLIP_INVERT_PROP, False)))
        return {"FINISHED"}


# --- camera ---------------------------------------------------------------------------------


class LABEL_VOLUMES_OT_frame_atlas(_Guarded, _NeedsAtlas, bpy.types.Operator):
    """Place the camera so that the whole atlas is in view (the seed's oblique view)"""

    bl_idname = "label_volumes.frame_atlas"
    bl_label = "Frame Atlas"
    bl_options = UNDOABLE

    def run(self, context: Any) -> set[str]:
        root = _root_or_error(context)
        lo, hi = _bounds(root)
        camera.frame_bounds_camera(context.scene, lo, hi, atlas_mod.world_matrix(root))
        _show_camera(context)
        return {"FINISHED"}


class LABEL_VOLUMES_OT_standard_view(_Guarded, _NeedsAtlas, bpy.types.Operator):
    """Look at the atlas from one anatomical side (from the atlas's orientation)"""

    bl_idname = "label_volumes.standard_view"
    bl_label = "Standard View"
    bl_options = UNDOABLE

    view: EnumProperty(name="View", items=VIEW_ITEMS, default="anterior")

    def run(self, context: Any) -> set[str]:
        root = _root_or_error(context)
        atlas = atlas_mod.atlas_from_root(root)
        lo, hi = atlas.bounds_mm()
        scene = context.scene
        r = scene.render
        aspect = (r.resolution_x * r.pixel_aspect_x) / (r.resolution_y * r.pixel_aspect_y)
        space = atlas.manifest.space
        cam = camera.standard_view(self.view, lo, hi, space, aspect=aspect)
        camera.set_vtk_camera(scene, cam, atlas_mod.world_matrix(root), bounds_mm=(lo, hi))
        if space.strip().upper() not in ("RAS", "LPS"):
            self.report({"WARNING"}, "the atlas's orientation is unknown: views assume RAS")
        _show_camera(context)
        return {"FINISHED"}


# --- render and export ----------------------------------------------------------------------


class LABEL_VOLUMES_OT_render_still(_Guarded, bpy.types.Operator):
    """Render a still with the panel's preset, size and background to the output path"""

    bl_idname = "label_volumes.render_still"
    bl_label = "Render Still"
    bl_options = REGISTER_ONLY

    filepath: StringProperty(
        name="Output", description="The image (default: the panel's output path)",
        subtype="FILE_PATH", options={"SKIP_SAVE"},
    )  # fmt: skip

    def run(self, context: Any) -> set[str]:
        from .scene_build import ensure_default_light

        scene = context.scene
        settings = scene.label_volumes
        path = _abspath(self.filepath or settings.render_path, "render output path")
        root = props.active_root(context)
        lit = root is not None and root.label_volumes.shading == "lit"
        configure_render(
            scene, preset=settings.render_preset, size=tuple(settings.render_size),
            background=tuple(settings.background), lit=lit,
        )  # fmt: skip
        if lit:
            ensure_default_light(scene)
        if scene.camera is None and root is not None:
            lo, hi = _bounds(root)
            camera.frame_bounds_camera(scene, lo, hi, atlas_mod.world_matrix(root))
        path.parent.mkdir(parents=True, exist_ok=True)
        written = render_still(scene, path)
        self.report({"INFO"}, f"rendered {written}")
        return {"FINISHED"}


class LABEL_VOLUMES_OT_export_vdb(_Guarded, _NeedsAtlas, bpy.types.Operator):
    """Write the atlas's per-structure VDBs, the combined atlas.vdb and atlas.json to a folder"""

    bl_idname = "label_volumes.export_vdb"
    bl_label = "Export VDB"
    bl_options = REGISTER_ONLY

    directory: StringProperty(name="Folder", subtype="DIR_PATH")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})
    overwrite: BoolProperty(
        name="Overwrite", description="Replace a folder that is not empty", default=False
    )

    def invoke(self, context: Any, event: Any) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def run(self, context: Any) -> set[str]:
        root = _root_or_error(context)
        out = export_atlas(
            atlas_mod.atlas_folder(root),
            _abspath(self.directory, "export folder"),
            overwrite=self.overwrite,
        )
        self.report({"INFO"}, f"exported the atlas to {out}")
        return {"FINISHED"}


classes = (
    LABEL_VOLUMES_OT_import_label_field,
    LABEL_VOLUMES_OT_load_atlas,
    LABEL_VOLUMES_OT_select_structures,
    LABEL_VOLUMES_OT_apply_opacity_selected,
    LABEL_VOLUMES_OT_add_clip_plane,
    LABEL_VOLUMES_OT_add_clip_box,
    LABEL_VOLUMES_OT_remove_clip,
    LABEL_VOLUMES_OT_invert_clip,
    LABEL_VOLUMES_OT_frame_atlas,
    LABEL_VOLUMES_OT_standard_view,
    LABEL_VOLUMES_OT_render_still,
    LABEL_VOLUMES_OT_export_vdb,
)

"""Loading operators: import a label field (converted into the cache, modal with progress),
load an already converted atlas folder, and remove an atlas with everything of it.

:class:`ConversionJob` is the plain (bpy-free) part of the import: a cancellable conversion into
the atlas cache, stepped by the operator's modal timer.
"""

import os
import time
from pathlib import Path
from typing import Any

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty

from ....convert import cache
from ....convert.errors import ArgumentError, InputError
from ....convert.grids.smoothing import DEFAULT_SMOOTH
from ....convert.labelcheck import (
    IMPORT_OPERATOR,
    INSIST_OPTION,
    LABELS_OPTION,
    IntensityImageError,
)
from ....convert.manifest import is_atlas_folder
from ....convert.readers import file_browser_glob
from ...properties import groups as props
from ...properties import sync
from ...scene import atlas as atlas_mod
from ...scene import camera
from ...scene.objects import ATLAS_PROP
from .common import ERRORS, UNDOABLE, Guarded, NeedsAtlas, abspath, root_or_error

LABEL_FIELD_GLOB = file_browser_glob()  # from the readers' table of formats


class ConversionJob:
    """A label field converted into the cache step by step; :meth:`cancel` leaves nothing.

    ``step()`` converts one more structure and returns True once the conversion is complete
    (at once when the cache already holds it). Errors propagate from ``step()``; the
    converter has then already removed what it wrote. A cache hit counts as a use of its
    folder; a finished conversion also applies the cache's cap (:func:`cache.record_use`).
    The conversion holds the cache folder's lock (:class:`cache.ConversionLock`) as the
    command line's does: while another process converts the same field, ``step()`` waits
    (returns False, ``what`` says so) and then uses that process's folder.
    ``labels`` and ``treat_as_labels`` are the command line's ``--labels`` and
    ``--treat-as-labels``; a field refused as an intensity image is refused in the words of
    the import operator's options.
    """

    def __init__(
        self,
        source: Path,
        colors: Path | None = None,
        smooth: float | None = None,
        labels: set[int] | None = None,
        treat_as_labels: bool = False,
    ):
        from ....convert.pipeline import ConvertOptions

        self.source = Path(source)
        self.colors = Path(colors) if colors else None
        self.smooth = DEFAULT_SMOOTH if smooth is None else float(smooth)
        self.folder = cache.cache_folder(self.source, self.colors, self.smooth, labels)
        self.name = atlas_mod.stem(self.source)
        self.done, self.total, self.what = 0, 0, f"reading {self.source.name}"
        self._steps = None
        self._lock = cache.ConversionLock(self.folder)
        self.finished = is_atlas_folder(self.folder)
        if self.finished:
            cache.record_use(self.folder, converted=False)
        else:
            self._options = ConvertOptions(colors=self.colors, smooth=self.smooth, labels=labels,
                                           treat_as_labels=treat_as_labels, force=True)  # fmt: skip

    @property
    def fraction(self) -> float:
        return 1.0 if self.finished else self.done / max(self.total, 1)

    def step(self) -> bool:
        if self.finished:
            return True
        if self._steps is None and not self._begin():
            return self.finished
        try:
            self.done, self.total, self.what = next(self._steps)
        except StopIteration:
            self._end()
            cache.record_use(self.folder, converted=True)
            return True
        except IntensityImageError as exc:
            self._end()
            raise InputError(exc.worded(IMPORT_OPERATOR)) from None
        except BaseException:
            self._end()
            raise
        return False

    def _begin(self) -> bool:
        """Take the folder's lock and start converting; False while another process holds
        the lock, or where it has just made the folder (then ``finished``)."""
        from ....convert.pipeline import iter_convert

        if not self._lock.acquire(wait=False):
            self.what = f"waiting for another process converting {self.source.name}"
            return False
        if is_atlas_folder(self.folder):  # made by the process that held the lock
            self._end()
            cache.record_use(self.folder, converted=False)
            return False
        self._steps = iter_convert(self.source, self.folder, self._options)
        return True

    def _end(self) -> None:
        self._steps = None
        self.finished = True
        self._lock.release()

    def run(self) -> Path:
        """Convert to completion; returns the atlas folder."""
        while not self.step():
            if self._steps is None:  # waiting for another process's conversion
                time.sleep(0.1)
        return self.folder

    def cancel(self) -> None:
        """Stop converting: the converter removes everything it wrote."""
        if self._steps is not None:
            self._steps.close()
        self._steps = None
        self.finished = True
        self._lock.release()


def labels_option(text: str) -> set[int] | None:
    """The import's Labels field (``1,4,10-20``) as the command line's ``--labels`` reads it;
    None where it is empty (every label). Its errors name the field, not the flag."""
    from ....convert.pipeline import parse_label_list

    if not text.strip():
        return None
    try:
        return parse_label_list(text)
    except ArgumentError as exc:  # "--labels: <why>"
        raise ArgumentError(f"{LABELS_OPTION}: {str(exc).removeprefix('--labels: ')}") from None


def after_load(context: Any, atlas: atlas_mod.Atlas) -> None:
    """Fill the new atlas's settings in, make it the panel's atlas, give the scene a camera;
    a scene new to Label Volumes gets the panel's preset now, so that Cycles settings changed
    before the first render stay the user's."""
    from ...render.job_scene import panel_render_settings, prepare_render
    from ...render.settings import preset_pending

    props.populate(atlas.root, atlas.manifest)
    scene = context.scene
    scene.label_volumes.atlas = atlas.root
    wanted = panel_render_settings(scene, atlas.root)
    if preset_pending(scene, wanted):
        prepare_render(scene, wanted, apply_preset=True, keep_world=True)
    if bpy.data.filepath:
        sync.make_paths_relative(os.path.dirname(bpy.data.filepath))
    if scene.camera is None:
        lo, hi = atlas.bounds_mm()
        camera.frame_bounds_camera(scene, lo, hi, atlas.atlas_to_world)


class LABEL_VOLUMES_OT_import_label_field(Guarded, bpy.types.Operator):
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
    labels: StringProperty(
        name=LABELS_OPTION,
        description="Convert only these labels, like 1,4,10-20 (empty: every label); a field "
        "that looks like an intensity image is then converted as asked",
        options={"SKIP_SAVE"},
    )
    treat_as_labels: BoolProperty(
        name=INSIST_OPTION,
        description="Convert the field even where it looks like an intensity image (MRI, CT): "
        "every distinct value becomes a structure",
        default=False,
        options={"SKIP_SAVE"},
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
        layout.prop(self, "labels")
        layout.prop(self, "treat_as_labels")

    def invoke(self, context: Any, event: Any) -> set[str]:
        self.modal = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def _job_from_props(self) -> ConversionJob:
        source = abspath(self.filepath, "label field")
        colors = abspath(self.color_table, "colour table") if self.color_table else None
        # The property is a 32-bit float: 0.6 reads back as 0.6000000238..., which would give
        # another cache key than the converter's 0.6. Six significant digits undo that.
        smooth = float(f"{self.smooth:.6g}") if self.properties.is_property_set("smooth") else None
        labels = labels_option(self.labels)
        return ConversionJob(source, colors, smooth, labels, self.treat_as_labels)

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
        atlas = atlas_mod.load_atlas(
            job.folder, scene=context.scene, name=job.name, source=job.source
        )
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


class LABEL_VOLUMES_OT_load_atlas(Guarded, bpy.types.Operator):
    """Load a converted atlas folder (atlas.json + structures/), or a BrainGlobe atlas or
    OME-Zarr label image folder (converted into the cache first)"""

    bl_idname = "label_volumes.load_atlas"
    bl_label = "Load Atlas Folder"
    bl_options = UNDOABLE

    directory: StringProperty(name="Atlas Folder", subtype="DIR_PATH")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})

    def invoke(self, context: Any, event: Any) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def run(self, context: Any) -> set[str]:
        from ....convert.readers import format_of

        folder = abspath(self.directory, "atlas folder")
        if not is_atlas_folder(folder) and format_of(folder) is not None:
            atlas = atlas_mod.load(folder, scene=context.scene)  # BrainGlobe, OME-Zarr
        else:
            atlas = atlas_mod.load_atlas(folder, scene=context.scene)
        after_load(context, atlas)
        self.report({"INFO"}, f"loaded {len(atlas.structures)} structures from {folder}")
        return {"FINISHED"}


class LABEL_VOLUMES_OT_remove_atlas(Guarded, NeedsAtlas, bpy.types.Operator):
    """Remove the atlas from the file with everything of it: root, structures, surfaces,
    clips, materials and collection (by its root's name, default the panel's atlas)"""

    bl_idname = "label_volumes.remove_atlas"
    bl_label = "Remove Atlas"
    bl_options = UNDOABLE

    name: StringProperty(name="Atlas", description="The atlas root's name", options={"SKIP_SAVE"})

    def run(self, context: Any) -> set[str]:
        root = bpy.data.objects.get(self.name) if self.name else root_or_error(context)
        if not props.is_atlas_root(root):
            raise InputError(f"{self.name!r} is not an atlas root")
        shown = next((c.name for c in root.users_collection if ATLAS_PROP in c), None)
        shown = shown or root.name
        count = atlas_mod.remove_atlas(root)
        scene = context.scene
        if scene.label_volumes.atlas is None:  # the panel shows another atlas, if any
            scene.label_volumes.atlas = next(
                (o for o in scene.objects if props.is_atlas_root(o)), None
            )
        self.report({"INFO"}, f"removed the atlas {shown} ({count} structures)")
        return {"FINISHED"}


classes = (
    LABEL_VOLUMES_OT_import_label_field,
    LABEL_VOLUMES_OT_load_atlas,
    LABEL_VOLUMES_OT_remove_atlas,
)

"""Handlers that keep the atlases consistent with what the user does outside the add-on.

- Clips deleted by hand (X in the viewport, ``bpy.ops.object.delete()``, the Outliner) stay
  in ``bpy.data`` parented to the root; after every depsgraph update the clip groups that use
  such a clip are rebuilt (:func:`..scene.clip.group_is_stale`, cheap: only the clips in use are
  looked at), and clips duplicated by hand are added.
- After undo/redo, after loading a file and before a render every clip group gets the full
  check (:func:`..scene.clip.sync_clip_group`).
- An atlas root deleted by hand (X in the viewport, ``bpy.ops.object.delete()``, the Outliner:
  unlinked from every scene, still in ``bpy.data``) takes its whole atlas with it, before the
  depsgraph evaluates that change, after undo/redo and after loading a file
  (:func:`remove_deleted_atlases`):
  otherwise its hidden structures would stay in the scene and the .blend would keep its
  objects, volumes, material and clip group, which root and structures keep alive for each
  other (orphan purge cannot free them).
- Before saving, atlas volume paths become relative to the .blend (:func:`make_paths_relative`).
- After loading a file, structure volumes whose grid files no longer resolve (a .blend copied
  to another folder) are re-pointed at the atlas folder recorded on the root
  (:func:`..scene.objects.resolve_grid_paths`); where that is gone too, rendering reports the error.

:func:`install` and :func:`uninstall` are called by :mod:`.groups` on (un)registering.
"""

from __future__ import annotations

import os
import threading
from typing import Any

import bpy
from bpy.app.handlers import persistent

from ...convert.errors import InputError
from ..scene import atlas, clip, objects, surfaces
from ..scene.userdata.material import follow_volume_look as user_data_look


def atlas_roots() -> list[Any]:
    """Every atlas root empty in the file (linked into a scene or not)."""
    return [o for o in bpy.data.objects if objects.ATLAS_PROP in o and o.type == "EMPTY"]


def deleted_roots() -> list[Any]:
    """The atlas roots deleted by hand: unlinked from every scene, still in ``bpy.data``
    (roots linked from a library are left alone)."""
    return [r for r in atlas_roots() if r.library is None and not r.users_scene]


def remove_deleted_atlases() -> int:
    """Remove the atlas of every root deleted by hand, with everything of it
    (:func:`..scene.atlas.remove_atlas`); returns how many atlases went."""
    roots = deleted_roots()
    for root in roots:
        atlas.remove_atlas(root)
    return len(roots)


def sync_all_clips() -> int:
    """Full clip check of every atlas; returns how many clip groups were rebuilt."""
    return sum(clip.sync_clip_group(root) for root in atlas_roots())


@persistent
def _before_depsgraph_update(*args: Any) -> None:
    # Before the evaluation, not after it: the relations are then rebuilt without the removed
    # objects. Removed after it, they would still be among the updates every later
    # depsgraph_update_post handler (ours or another add-on's) reads: freed memory, a crash.
    remove_deleted_atlases()


@persistent
def _on_depsgraph_update(scene: Any, depsgraph: Any = None) -> None:
    stale = {}
    for group in bpy.data.node_groups:
        root = group.get(clip.CLIP_ROOT_PROP)
        if root is not None and clip.group_is_stale(root, group):
            stale[root.name] = root
    for update in getattr(depsgraph, "updates", ()):
        obj = getattr(update.id, "original", update.id)
        if not isinstance(obj, bpy.types.Object) or not clip.is_clip(obj):
            continue
        root = obj.parent
        group = root.get(clip.CLIP_GROUP_PROP) if root is not None else None
        if group is not None and obj not in clip.group_clips(group) and clip.in_scene(obj):
            stale[root.name] = root  # a clip duplicated (Shift+D) or linked back by hand
    for root in stale.values():
        clip.rebuild_clip_group(root)


@persistent
def _on_undo(*args: Any) -> None:
    remove_deleted_atlases()  # a redo back to right after the root's delete
    sync_all_clips()


@persistent
def _on_load(*args: Any) -> None:
    remove_deleted_atlases()  # a file saved before deleted roots took their atlas along
    for root in atlas_roots():
        clip.sync_clip_group(root)
        try:
            objects.resolve_grid_paths(root)
        except InputError as exc:
            print(f"Label Volumes: {exc}")  # rendering reports it; nothing else can here


@persistent
def _on_render_pre(*args: Any) -> None:
    # Interactive renders run this in a render thread: the depsgraph handler has already
    # caught up there. Scripted renders (and the add-on's own) run it on the main thread.
    if threading.current_thread() is threading.main_thread():
        sync_all_clips()
        scene = args[0] if args and isinstance(args[0], bpy.types.Scene) else None
        for root in atlas_roots():  # surfaces follow the volume look; transparent bounces
            if scene is not None:
                surfaces.prepare_scene(scene, root)
            user_data_look(root)  # so do the points and neurons


def make_paths_relative(base_dir: str) -> int:
    """Make the file paths of every atlas volume relative to ``base_dir``; returns how many.

    Paths on another drive (Windows) or already relative are left alone.
    """
    changed = 0
    for obj in bpy.data.objects:
        if obj.type != "VOLUME" or objects.LABEL_PROP not in obj or obj.library is not None:
            continue
        volume = obj.data
        if volume.library is not None or volume.filepath.startswith("//"):
            continue
        try:
            rel = bpy.path.relpath(volume.filepath, start=base_dir)
        except ValueError:
            continue
        if rel != volume.filepath:
            volume.filepath = rel
            changed += 1
    return changed


@persistent
def _save_pre(filepath: str = "", *args: Any) -> None:
    """Before saving: atlas volume paths relative to the .blend.

    A saved file's paths are made relative to its current folder: Blender then rebases
    relative paths itself when "Save As" moves the file ("Remap Relative", on by default). An
    unsaved file's paths are made relative to the folder it is being saved to.
    """
    base = bpy.data.filepath or filepath
    if base:
        make_paths_relative(os.path.dirname(os.path.abspath(base)))


HANDLERS = (
    ("save_pre", _save_pre),
    ("depsgraph_update_pre", _before_depsgraph_update),
    ("depsgraph_update_post", _on_depsgraph_update),
    ("undo_post", _on_undo),
    ("redo_post", _on_undo),
    ("load_post", _on_load),
    ("render_pre", _on_render_pre),
)


def install() -> None:
    """Append the handlers (once)."""
    for kind, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, kind)
        if handler not in handlers:
            handlers.append(handler)


def uninstall() -> None:
    """Remove the handlers, also copies left by an earlier import of this module (a reload)."""
    for kind, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, kind)
        for h in list(handlers):
            if h is handler or (
                getattr(h, "__module__", None) == __name__
                and getattr(h, "__name__", None) == handler.__name__
            ):
                handlers.remove(h)

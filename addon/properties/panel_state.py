"""The panel's state saved with a rendered scene, so that a ``--save-blend`` file opens ready
to edit (the panel shows the atlas, its structure list and the job's render settings).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from ..plan.jobs import RenderJob, image_paths
from ..scene.atlas import Atlas
from . import groups as properties

__all__ = ["panel_properties", "store_panel_state"]


def store_panel_state(scene: Any, atlas: Atlas, job: RenderJob) -> None:
    """Make the scene open ready to edit: the panel shows the atlas and its structure list,
    and its render settings are the job's, so *Render* renders what the job rendered."""

    properties.populate(atlas.root, atlas.manifest)
    s = scene.label_volumes
    s.atlas = atlas.root
    s.render_preset = job.preset
    s.render_device = job.device
    s.render_size = job.size
    s.background = job.background
    s.transparent = job.transparent
    s.render_path = str(image_paths(job)[-1])  # the view the saved camera shows


@contextlib.contextmanager
def panel_properties() -> Iterator[None]:
    """The add-on's properties registered for the block (where they are not already), so that
    a saved scene carries the panel's state."""
    import bpy

    if hasattr(bpy.types.Scene, "label_volumes"):
        yield
        return

    for cls in properties.classes:
        bpy.utils.register_class(cls)
    properties.on_register()
    try:
        yield
    finally:
        properties.on_unregister()
        for cls in reversed(properties.classes):
            bpy.utils.unregister_class(cls)

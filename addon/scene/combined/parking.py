"""Structures out of the scene while their combined volume renders.

A structure that a combined volume stands in for keeps rendering nothing (its ray visibility
is off, :func:`.volume.choose_volumes`), yet Cycles still syncs it: its grids go to the device
too. Measured on 3,997 cell structures at 300 px: 3.75 GB peak with the structures in the
scene, 1.95 GB with them out of it. So for the render itself they leave the scene: each is
linked into a collection of no scene's and unlinked from its own, then put back as it was,
whatever happens (their parent, the atlas root, is untouched).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from ..objects import atlas_roots, structure_objects
from .volume import MEMBER_PROP, combined_object

__all__ = ["PARKING", "members_parked"]

#: The holding collection's name while a render runs.
PARKING = "Label Volumes structures out of the render"


@contextlib.contextmanager
def members_parked(scene: Any) -> Iterator[int]:
    """Within: the structures of ``scene``'s atlases that a rendered combined volume stands
    in for are out of the scene; yields how many."""
    import bpy

    moved: list[tuple[Any, list[Any]]] = []
    for root in atlas_roots(scene):
        combined = combined_object(root)
        if combined is None or combined.hide_render:
            continue
        for obj in structure_objects(root).values():
            if MEMBER_PROP in obj:
                moved.append((obj, list(obj.users_collection)))
    if not moved:
        yield 0
        return
    hold = bpy.data.collections.new(PARKING)
    try:
        for obj, collections in moved:
            hold.objects.link(obj)
            for collection in collections:
                collection.objects.unlink(obj)
        yield len(moved)
    finally:
        for obj, collections in moved:
            for collection in collections:
                if obj.name not in collection.objects:
                    collection.objects.link(obj)
        bpy.data.collections.remove(hold)

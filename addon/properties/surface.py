"""The panel's surface properties (issue 10), declared in :mod:`.groups` from these makers.

Per structure ``display`` (volume, surface, both) and ``surface_opacity`` read and write the
volume object's properties (:func:`..scene.look.set_structure_look`); the atlas-wide ``look`` and
``surface_opacity`` set every structure. Choosing surface or both loads the meshes (made from
the label field where the atlas folder has none, saying so on the console); the
*Load Surfaces* operator (:mod:`..ui.operators.surfaces`) does the same with a report.
"""

from __future__ import annotations

from typing import Any

from bpy.props import EnumProperty, FloatProperty

from ..plan.looks import DEFAULT_DISPLAY, DEFAULT_SURFACE_ALPHA, DISPLAY_MODES
from ..scene import surfaces
from ..scene.look import set_structure_look
from .updates import set_look, set_look_of_all, suspended

DISPLAY_ITEMS = [
    ("volume", "Volume", "The structure's volume (its grid)"),
    ("surface", "Surface", "The structure's surface mesh (made from the label field if needed)"),
    ("both", "Both", "The volume inside its surface"),
]


def console(line: str) -> None:
    """Progress of meshes made from a property change: the console (the operator reports)."""
    print(f"Label Volumes: {line}")


def load_surfaces(root: Any) -> None:
    """Surface objects for every structure shown as surface or both (meshes made if needed)."""
    if root is not None:
        surfaces.ensure_surfaces(root, say=console)


def _get_display(self: Any) -> int:
    obj = self.object
    mode = DEFAULT_DISPLAY if obj is None else surfaces.display_of(obj)
    return DISPLAY_MODES.index(mode)


def _set_display(self: Any, value: int) -> None:
    obj = self.object
    if obj is None or suspended():
        return
    set_structure_look(obj, display=DISPLAY_ITEMS[value][0])
    load_surfaces(obj.parent)


def _get_surface_opacity(self: Any) -> float:
    obj = self.object
    return DEFAULT_SURFACE_ALPHA if obj is None else surfaces.surface_alpha_of(obj)


def _set_surface_opacity(self: Any, value: float) -> None:
    set_look(self, surface_alpha=float(value))


def _update_look(self: Any, context: Any) -> None:
    if suspended():
        return
    set_look_of_all(self.structures, display=self.look)
    load_surfaces(self.id_data)


def _update_surface_opacity(self: Any, context: Any) -> None:
    set_look_of_all(self.structures, surface_alpha=self.surface_opacity)


def structure_display() -> Any:
    """The per-structure display property (reads and writes the volume object)."""
    return EnumProperty(
        name="Show", description="What the structure shows: volume, surface or both",
        items=DISPLAY_ITEMS, get=_get_display, set=_set_display,
    )  # fmt: skip


def structure_surface_opacity() -> Any:
    """The per-structure surface opacity (reads and writes the volume object)."""
    return FloatProperty(
        name="Surface Opacity", description="The structure's surface opacity (one layer)",
        min=0.0, max=1.0, default=DEFAULT_SURFACE_ALPHA, subtype="FACTOR",
        get=_get_surface_opacity, set=_set_surface_opacity,
    )  # fmt: skip


def atlas_look() -> Any:
    """The atlas-wide display property: sets every structure's."""
    return EnumProperty(
        name="Show", description="What every structure shows: volume, surface or both",
        items=DISPLAY_ITEMS, default="volume", update=_update_look,
    )  # fmt: skip


def atlas_surface_opacity() -> Any:
    """The atlas-wide surface opacity: sets every structure's."""
    return FloatProperty(
        name="Surface Opacity", description="Every structure's surface opacity (one layer)",
        min=0.0, max=1.0, default=DEFAULT_SURFACE_ALPHA, subtype="FACTOR",
        update=_update_surface_opacity,
    )  # fmt: skip


def populate(settings: Any, first: Any | None) -> None:
    """The atlas-wide look from the first structure (called with updates suspended)."""
    if first is not None:
        settings.look = surfaces.display_of(first)
        settings.surface_opacity = surfaces.surface_alpha_of(first)


def update_shading(root: Any) -> None:
    """The surface material follows a shading change of the atlas."""
    from ..scene.surface_material import follow_volume_look

    follow_volume_look(root)

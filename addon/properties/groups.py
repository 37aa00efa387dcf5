"""The add-on's properties: per-atlas settings on the atlas root, UI settings on the scene.

Where the settings live: every atlas's structure list and atlas-wide look are a PointerProperty
``label_volumes`` (:class:`LabelVolumesAtlasSettings`) on its *root empty* Object, not on the
Scene. The settings then belong to the atlas they describe: several atlases in one scene each
keep their own list, :func:`..scene.atlas.remove_atlas` (or reloading) deletes them with the root so
nothing goes stale, and appending or linking an atlas's collection into another .blend carries
its settings along. The Scene only holds what is not per atlas (``Scene.label_volumes``,
:class:`LabelVolumesSceneSettings`): which atlas the panel shows, render and export settings.

Every property is an RNA property, so edits are undoable and saved with the .blend. The update
callbacks write the structure objects' custom properties (:func:`..scene.look.set_structure_look`)
or the shared material's value nodes (:func:`..scene.volume_material.set_shading`,
:func:`..scene.volume_material.set_edge_emphasis`): no node tree is ever rebuilt.

Paths: a ``save_pre`` handler makes the atlas volumes' file paths relative to the .blend (see
:func:`.sync.make_paths_relative`), so a project folder holding the .blend and its atlas can
move.
"""

from typing import Any

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    IntVectorProperty,
    PointerProperty,
    StringProperty,
)

from ...convert.manifest import Manifest
from ..plan import looks
from ..plan.jobs import DEFAULT_DEVICE, DEVICE_HELP
from ..plan.presets import DEFAULT_BACKGROUND, DEFAULT_PRESET, DEFAULT_SIZE, preset_items
from ..plan.transfer import MAX_ALPHA
from ..scene import objects, surfaces
from ..scene import volume_material as materials
from . import surface as surface_props
from . import sync
from .figure import LabelVolumesFigureSettings
from .updates import set_look, set_look_of_all, suspended, updates_suspended

SHADING_ITEMS = [
    ("emission", "Emission", "Colour is emitted, light only absorbed (VTK with shading off)"),
    (
        "lit",
        "Lit",
        "Colour is the scattering albedo, lit by the sun lights and the world with "
        "shadows, at about emission's cost (the light each voxel receives is precomputed)",
    ),
    (
        "lit-traced",
        "Lit (traced)",
        "The lit look path-traced: every light kind, slower, noisier at few samples",
    ),
]
PRESET_ITEMS = preset_items()  # names and tooltips from the one preset table
DEVICE_ITEMS = [
    (d, d.upper() if len(d) == 3 else d.capitalize(), h) for d, h in DEVICE_HELP.items()
]

# --- lookups --------------------------------------------------------------------------------


def is_atlas_root(obj: Any) -> bool:
    """Whether ``obj`` is the root empty of a loaded atlas."""
    return obj is not None and obj.type == "EMPTY" and objects.ATLAS_PROP in obj


def name_matches(name: str, pattern: str) -> bool:
    """The structure list's name filter: a case-insensitive substring, or a glob with * ? [."""
    from fnmatch import fnmatchcase

    pattern = pattern.strip().lower()
    if not pattern:
        return True
    name = name.lower()
    if any(c in pattern for c in "*?["):
        return fnmatchcase(name, pattern)
    return pattern in name


def present_items(settings: Any) -> list[Any]:
    """The structure list's items whose object is still in a scene (not deleted by hand);
    groups (hierarchy rows without voxels) are not among them."""
    linked = objects.objects_in_scenes()
    return [
        item for item in settings.structures
        if item.object is not None and item.object.as_pointer() in linked
    ]  # fmt: skip


def active_root(context: Any) -> Any | None:
    """The atlas the panel works on: the scene's chosen atlas, else the active object's."""
    scene = getattr(context, "scene", None)
    if scene is None:
        return None
    root = scene.label_volumes.atlas
    if is_atlas_root(root):
        return root
    obj = getattr(context, "active_object", None)
    while obj is not None:
        if is_atlas_root(obj):
            return obj
        obj = obj.parent
    return None


# --- update callbacks -----------------------------------------------------------------------


def _get_color(self: Any) -> tuple[float, ...]:
    obj = self.object
    if obj is None:
        return looks.DEFAULT_COLOR_SRGB
    return tuple(obj.get(materials.COLOR_SRGB_PROP, looks.DEFAULT_COLOR_SRGB))


def _set_color(self: Any, value: Any) -> None:
    set_look(self, color_srgb=tuple(value))


def _get_opacity(self: Any) -> float:
    obj = self.object
    alpha = looks.DEFAULT_ALPHA if obj is None else obj.get(materials.ALPHA_PROP)
    return min(float(looks.DEFAULT_ALPHA if alpha is None else alpha), MAX_ALPHA)


def _set_opacity(self: Any, value: float) -> None:
    set_look(self, alpha=float(value))


def _get_visible(self: Any) -> bool:
    obj = self.object
    return obj is not None and surfaces.structure_visible(obj)  # its volume or its surface


def _set_visible(self: Any, value: bool) -> None:
    set_look(self, visible=bool(value))


def _get_clipped(self: Any) -> bool:
    obj = self.object
    return obj is None or float(obj.get(materials.CLIPPED_PROP, 1.0)) > 0.5


def _set_clipped(self: Any, value: bool) -> None:
    set_look(self, clipped=bool(value))


def _update_opacity(self: Any, context: Any) -> None:
    set_look_of_all(self.structures, alpha=self.opacity, unit_distance_mm=self.unit_distance)


def _update_unit_distance(self: Any, context: Any) -> None:
    set_look_of_all(self.structures, unit_distance_mm=self.unit_distance)


def _update_shading(self: Any, context: Any) -> None:
    if suspended():
        return
    material = objects.atlas_material_of(self.id_data)
    if material is not None:
        materials.set_shading(material, self.shading)
        surface_props.update_shading(self.id_data)


def _update_edge(self: Any, context: Any) -> None:
    if suspended():
        return
    material = objects.atlas_material_of(self.id_data)
    if material is not None:
        materials.set_edge_emphasis(material, self.edge_emphasis)


def _poll_atlas(self: Any, obj: Any) -> bool:
    return is_atlas_root(obj)


# --- property groups ------------------------------------------------------------------------


class LabelVolumesStructure(bpy.types.PropertyGroup):
    """One structure of an atlas: its look, visibility and clipping.

    Colour, opacity, visibility and clipping are not stored here: they read and write the
    structure object itself (its ``hide_render`` and the custom properties the shader reads),
    so hiding it in the Outliner or editing its properties shows in the list and the other way
    round: one source of truth per structure.
    """

    label: IntProperty(
        name="Label",
        description="The structure's label value (above 2^31 - 1 wrapped: see item_label)",
    )
    name: StringProperty(name="Name", description="The structure's name")
    acronym: StringProperty(name="Acronym", description="The atlas's short name, if any")
    id_path: StringProperty(
        name="Path", description="Labels from the hierarchy's root down to this one (a, b, c)"
    )
    depth: IntProperty(name="Depth", description="Depth in the atlas's hierarchy", min=0)
    is_group: BoolProperty(
        name="Group", description="A parent in the hierarchy without voxels of its own"
    )
    has_children: BoolProperty(name="Has Children", description="Structures lie below it")
    expanded: BoolProperty(
        name="Expanded", description="Show the structures below it in the list", default=True
    )
    object: PointerProperty(
        name="Object", type=bpy.types.Object, description="The structure's volume object"
    )
    color: FloatVectorProperty(
        name="Colour",
        description="The structure's colour (sRGB, as in colour tables)",
        subtype="COLOR_GAMMA",
        size=3,
        min=0.0,
        max=1.0,
        default=looks.DEFAULT_COLOR_SRGB,
        get=_get_color,
        set=_set_color,
    )
    opacity: FloatProperty(
        name="Opacity",
        description="Opacity per unit distance (VTK's scalar opacity)",
        min=0.0,
        max=MAX_ALPHA,
        default=looks.DEFAULT_ALPHA,
        get=_get_opacity,
        set=_set_opacity,
    )
    visible: BoolProperty(
        name="Visible",
        description="Show the structure in the viewport and renders (the object's Disable in "
        "Renders and Hide in Viewport)",
        default=True,
        get=_get_visible,
        set=_set_visible,
    )
    clipped: BoolProperty(
        name="Clipped",
        description="Cut the structure by the atlas's clip objects (off: never clipped)",
        default=True,
        get=_get_clipped,
        set=_set_clipped,
    )
    selected: BoolProperty(
        name="Selected", description="Selected for 'apply opacity to selected'", default=False
    )
    display: surface_props.structure_display()
    surface_opacity: surface_props.structure_surface_opacity()


class LabelVolumesAtlasSettings(bpy.types.PropertyGroup):
    """Per-atlas settings, on the atlas root empty (``Object.label_volumes``)."""

    structures: CollectionProperty(type=LabelVolumesStructure)
    active_index: IntProperty(name="Active Structure", default=0)
    name_filter: StringProperty(
        name="Filter",
        description="Show only structures whose name contains this (or matches this glob); "
        "select all/none/invert act on the shown structures",
        options={"TEXTEDIT_UPDATE"},
    )
    opacity: FloatProperty(
        name="Opacity",
        description="Atlas-wide opacity per unit distance: sets every structure's opacity",
        min=0.0,
        max=MAX_ALPHA,
        default=looks.DEFAULT_ALPHA,
        update=_update_opacity,
    )
    selection_opacity: FloatProperty(
        name="Selected Opacity",
        description="The opacity 'apply opacity to selected' gives the selected structures",
        min=0.0,
        max=MAX_ALPHA,
        default=looks.DEFAULT_ALPHA,
    )
    unit_distance: FloatProperty(
        name="Unit Distance",
        description="The distance (mm) over which a structure's opacity applies; an atlas "
        "starts at its own, one voxel's edge",
        min=1e-6,
        soft_max=100.0,
        default=looks.DEFAULT_UNIT_DISTANCE_MM,
        unit="NONE",
        update=_update_unit_distance,
    )
    shading: EnumProperty(
        name="Shading", items=SHADING_ITEMS, default="emission", update=_update_shading
    )
    edge_emphasis: FloatProperty(
        name="Edge Emphasis",
        description="0 = off; 1 = interiors transparent, only boundaries remain",
        min=0.0,
        max=1.0,
        default=0.0,
        subtype="FACTOR",
        update=_update_edge,
    )
    look: surface_props.atlas_look()
    surface_opacity: surface_props.atlas_surface_opacity()


class LabelVolumesSceneSettings(bpy.types.PropertyGroup):
    """Scene-wide UI settings (``Scene.label_volumes``)."""

    atlas: PointerProperty(
        name="Atlas",
        type=bpy.types.Object,
        poll=_poll_atlas,
        description="The atlas (its root empty) the panel shows",
    )
    render_preset: EnumProperty(name="Preset", items=PRESET_ITEMS, default=DEFAULT_PRESET)
    render_device: EnumProperty(
        name="Device",
        items=DEVICE_ITEMS,
        default=DEFAULT_DEVICE,
        description="Where Cycles renders (set with the preset; another device than the CPU "
        "on every render)",
    )
    render_size: IntVectorProperty(
        name="Size", description="Render width and height in pixels", size=2, min=1,
        soft_max=4096, default=DEFAULT_SIZE,
    )  # fmt: skip
    background: FloatVectorProperty(
        name="Background",
        description="The world colour behind the atlas (sRGB)",
        subtype="COLOR_GAMMA",
        size=3,
        min=0.0,
        max=1.0,
        default=DEFAULT_BACKGROUND,
    )
    transparent: BoolProperty(
        name="Transparent",
        description="Transparent film: alpha 0 where only the world is seen (PNG, EXR, TIFF)",
        default=False,
    )
    render_path: StringProperty(
        name="Output",
        description="The rendered still (// = next to the .blend)",
        subtype="FILE_PATH",
        default="//label_volumes.png",
    )
    figure: PointerProperty(type=LabelVolumesFigureSettings, name="Figure")


# --- filling the settings in ----------------------------------------------------------------


def populate(root: Any, manifest: Manifest | None = None) -> None:
    """Fill the root's settings from its structure objects (their current look).

    Called after loading an atlas; the manifest (if given) orders the list and gives names.
    """
    from .tree import fill_items

    structures = objects.structure_objects(root)
    settings = root.label_volumes
    with updates_suspended():
        fill_items(settings.structures, structures, manifest)  # the tree where there is one
        first = next(iter(structures.values()), None)
        if first is not None:
            alpha = first.get(materials.ALPHA_PROP, looks.DEFAULT_ALPHA)
            settings.opacity = min(float(alpha), MAX_ALPHA)
            settings.unit_distance = float(
                first.get(materials.UNIT_DISTANCE_PROP, looks.DEFAULT_UNIT_DISTANCE_MM)
            )
        surface_props.populate(settings, first)
        material = objects.atlas_material_of(root)
        if material is not None:
            settings.shading = materials.shading(material)
            settings.edge_emphasis = float(material.get(materials.EDGE_PROP, 0.0))
        settings.active_index = 0


classes = (LabelVolumesStructure, LabelVolumesAtlasSettings, LabelVolumesFigureSettings,
           LabelVolumesSceneSettings)  # fmt: skip


def on_register() -> None:
    """Attach the settings to Object and Scene; install :mod:`.sync`'s handlers."""
    bpy.types.Object.label_volumes = PointerProperty(type=LabelVolumesAtlasSettings)
    bpy.types.Scene.label_volumes = PointerProperty(type=LabelVolumesSceneSettings)
    sync.install()


def on_unregister() -> None:
    """Undo :func:`on_register`."""
    sync.uninstall()
    for owner in (bpy.types.Scene, bpy.types.Object):
        if hasattr(owner, "label_volumes"):
            del owner.label_volumes

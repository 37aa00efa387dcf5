"""An atlas rendered as one combined volume object instead of one volume object per structure.

Why: every ray crosses the bounds of many overlapping volume objects, which costs Cycles time
and leaves dotted speckle where thin structures lie over others (the seed's superior view).
The structures' emission-absorption is linear in their densities, so their grids can be summed
into one extinction and one emission grid (:mod:`....convert.grids.combine`) that render the
same image (:func:`..volume_material.combined_material`).

What the combined volume renders: the structures whose volume shows (not hidden, not shown as
surface only) and that need nothing of their own: each keeps its own object where it has a
material other than the atlas's, was moved off the atlas's frame or has ray visibility
switched off by hand. Atlas-wide, edge emphasis needs each structure's own shader (its factor
is not linear in the density): then every structure renders as its own object, as before.
Emission and lit shading, linear and display compositing, clipping and structures exempt
from it (their own pair of grids) and surfaces (mesh objects beside it) are all combined.

How: :func:`choose_volumes` runs before every render (:func:`...render.job_scene.prepare_render`,
the command line's and the panel's). It hashes what the grids depend on (each member's grid
file, extinction, colour as blended, clipping: :func:`....convert.grids.combine.combined_key`)
and compares it with the key stored on the combined object (``lv_combined_key``): any edit of
opacity, colour, visibility, unit distance or clipping, in a job or the panel, changes the key,
and the grids are rebuilt (or found again in the render cache, where files are kept by key).
Members keep their visibility (``hide_render`` is the structure's visibility, as the panel
shows it): their ray visibility is switched off instead (the original flags are kept in
``lv_in_combined`` and given back by :func:`use_objects`). The combined object is a child of
the atlas root, invisible in the solid viewport, and is removed with the atlas.

Detail follows the render (:mod:`.detail`): where the atlas's voxels are much smaller than a
pixel of the render at the atlas's nearest depth, the combined grids are built from blocks of
2 voxels along an axis (their means) that each span at most two thirds of a pixel, with a key
of their own; a render whose pixels are as fine as the voxels builds them from the atlas's own
voxels.

Moving clip planes and boxes needs no rebuild: the combined material uses the atlas's clip
group like the structures' material. The combined volume lives only while Label Volumes
renders: the command line's scene holds it (and removes it before ``--save-blend``), the
panel's *Render* makes it for that render and removes it after
(:func:`...render.job_scene.combined_volumes`), so Blender's own F12 and saved files render
the structures' own objects, never a combined volume left stale by a later edit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ....convert.cache import cache_root
from ....convert.errors import ArgumentError, InputError
from ....convert.grids.combine import (
    CombinedGrids,
    Part,
    combine_grids,
    combined_file,
    combined_key,
    prune_combined,
)
from ....convert.grids.hemispheres import hemisphere_mask
from ....convert.grids.shadow import LightGrid
from ....convert.manifest import read_manifest, time_point_file
from ....convert.progress import Say, say_nothing
from .. import volume_material as materials
from ..clip import clip_group
from ..objects import (
    HEMISPHERE_PROP,
    atlas_folder,
    atlas_material_of,
    atlas_roots,
    link_beside_root,
    structure_objects,
    time_point,
)
from .detail import FULL, detail_factor
from .lighting import lit_file, scene_lighting

__all__ = [
    "COMBINED_PROP",
    "KEY_PROP",
    "MEMBER_PROP",
    "Volumes",
    "choose_volumes",
    "combined_object",
    "discard_combined",
    "prepare_volumes",
    "use_objects",
]

COMBINED_PROP = "lv_combined"  # on the combined volume object: True
KEY_PROP = "lv_combined_key"  # on it: the key of the grids it holds
MEMBER_PROP = "lv_in_combined"  # on a structure it renders: its own ray flags, as bits
VOLUMES_PROP = "lv_volumes"  # on the root: the line of the representation last chosen
#: Fewer structures to render than this: each renders as its own object (nothing to gain);
#: under fast lit shading one is enough (its light grid lives in the combined volume).
MIN_STRUCTURES = 2
FEW = "fewer than two structures to combine"
RAYS = (
    "visible_camera",
    "visible_diffuse",
    "visible_glossy",
    "visible_transmission",
    "visible_volume_scatter",
    "visible_shadow",
)


@dataclass(frozen=True)
class Volumes:
    """How an atlas renders its structures' volumes."""

    #: Structures rendered by the combined volume (0: it is not used).
    combined: int
    #: Structures rendered as their own volume objects.
    objects: int
    #: Why structures render as their own objects ("" where none do).
    reason: str = ""
    #: The grids, where built for this render (None: reused).
    built: CombinedGrids | None = None
    #: Lit shading: its light grid, where built for this render (None: reused or none).
    lit: LightGrid | None = None
    #: Why lit shading is path-traced although fast lit was asked for ("" where it is not).
    traced: str = ""
    #: The combined grids' voxels: blocks of this many of the atlas's along each index axis
    #: (:mod:`.detail`).
    factor: tuple[int, int, int] = FULL

    def line(self, *, build: bool = True) -> str:
        """One line for the render's progress: which path, for how many, and why (and, with
        ``build``, what building the grids took)."""
        if not self.combined:
            why = f" ({self.reason})" if self.reason else ""
            return f"volumes: {_objects(self.objects)}{why}"
        text = f"volumes: one combined volume of {self.combined} structures"
        if self.factor != FULL:
            blocks = " x ".join(str(n) for n in self.factor)
            text += f" in blocks of {blocks} voxels (each smaller than a pixel)"
        if self.objects:
            text += f", {self.objects} as their own objects ({self.reason})"
        if self.built is not None and build:
            b = self.built
            text += f" (grids built in {b.seconds:.1f} s, {b.file_bytes / 1e6:.0f} MB)"
        if self.lit is not None and build:
            text += f"; light grid in {self.lit.seconds:.1f} s"
        if self.traced:
            text += f"; lit shading path-traced ({self.traced})"
        return text


def _objects(n: int) -> str:
    return f"{n} volume object" if n == 1 else f"{n} volume objects"


def combined_object(root: Any) -> Any | None:
    """The combined volume object of the atlas of ``root``, if made."""
    return next((c for c in root.children if c.get(COMBINED_PROP)), None)


def _rays(obj: Any) -> int:
    return sum(1 << n for n, attr in enumerate(RAYS) if getattr(obj, attr))


def _identity(matrix: Any) -> bool:
    return all(
        abs(matrix[r][c] - (1.0 if r == c else 0.0)) < 1e-9 for r in range(4) for c in range(4)
    )


def _own_reason(obj: Any, material: Any) -> str | None:
    """Why structure ``obj`` must render as its own object (None: it can be combined)."""
    mats = obj.data.materials
    if not len(mats) or mats[0] is not material:
        return "a material of its own"
    if not (_identity(obj.matrix_basis) and _identity(obj.matrix_parent_inverse)):
        return "moved off the atlas"
    if MEMBER_PROP not in obj and _rays(obj) != (1 << len(RAYS)) - 1:
        return "ray visibility of its own"
    import bpy

    if not Path(bpy.path.abspath(obj.data.filepath, library=obj.data.library)).is_file():
        return "its grid file is missing"
    return None


def _members(root: Any, material: Any, least: int) -> tuple[list[Any], list[Any], str]:
    """(structures to combine, at least ``least`` or none; structures rendering as their own
    objects; why the latter)."""
    shown = [o for o in structure_objects(root).values() if not o.hide_render]
    if material is None:
        return [], shown, ""
    if float(material.get(materials.EDGE_PROP, 0.0)) > 0.0:
        return [], shown, "edge emphasis needs each structure's own shader"
    members, own, reasons = [], [], []
    for obj in shown:
        reason = _own_reason(obj, material)
        (members if reason is None else own).append(obj)
        if reason is not None and reason not in reasons:
            reasons.append(reason)
    if len(members) < least:
        return [], shown, FEW if members else ""
    return members, own, "; ".join(reasons)


def _parts(members: list[Any], display: bool, scene: Any) -> list[Part]:
    import bpy

    def file(o: Any) -> Path:  # of a series: the time point the scene's frame shows
        path = bpy.path.abspath(o.data.filepath, library=o.data.library)
        t = time_point(scene, o.data)
        return Path(path if t is None else time_point_file(path, t)).resolve()

    color_prop = materials.COLOR_SRGB_PROP if display else materials.COLOR_PROP
    return [
        Part(
            file=file(o),
            extinction=float(o.get(materials.EXTINCTION_PROP, 0.0)),
            color=tuple(float(c) for c in o.get(color_prop, (1.0, 1.0, 1.0))),
            clipped=float(o.get(materials.CLIPPED_PROP, 1.0)) > 0.5,
        )
        for o in members
    ]


def _combined_volume(root: Any, path: Path, key: str, material: Any) -> Any:
    """The atlas's combined volume object, made where missing, holding the grids of ``path``."""
    import bpy

    obj = combined_object(root)
    if obj is None:
        name = f"{root.name.removesuffix(' root')} combined"
        volume = bpy.data.volumes.new(name)
        volume.render.space = "OBJECT"
        volume.display.density = 0.0  # the structures show in the viewport, not this
        volume.display.wireframe_type = "NONE"
        obj = bpy.data.objects.new(name, volume)
        obj[COMBINED_PROP] = True
        obj.hide_select = True
        link_beside_root(root, obj)
    volume = obj.data
    volume.render.precision = "HALF"  # Cycles' copy in 16-bit floats: 3,997 cells 2.36 -> 1.95 GB
    if obj.get(KEY_PROP) != key or Path(volume.filepath) != path or not volume.grids.is_loaded:
        volume.grids.unload()
        volume.filepath = str(path)
        volume.grids.load()
        if not volume.grids.is_loaded:
            raise InputError(f"cannot load {path}: {volume.grids.error_message or 'unknown'}")
        obj[KEY_PROP] = key
    materials.assign_material(obj, material)
    obj.hide_render = False
    return obj


def _switch(root: Any, members: list[Any]) -> None:
    """Members' ray visibility off (their own flags kept), everyone else's given back."""
    chosen = {o.as_pointer() for o in members}
    for obj in structure_objects(root, deleted=True).values():
        if obj.as_pointer() in chosen:
            if MEMBER_PROP not in obj:
                obj[MEMBER_PROP] = _rays(obj)
            for attr in RAYS:
                if getattr(obj, attr):
                    setattr(obj, attr, False)
        elif MEMBER_PROP in obj:
            bits = int(obj[MEMBER_PROP])
            for n, attr in enumerate(RAYS):
                setattr(obj, attr, bool(bits >> n & 1))
            del obj[MEMBER_PROP]


def use_objects(root: Any) -> None:
    """Render the atlas's structures as their own volume objects again (the combined volume,
    if made, is kept for later but not rendered)."""
    _switch(root, [])
    obj = combined_object(root)
    if obj is not None and not obj.hide_render:
        obj.hide_render = True


def discard_combined(root: Any) -> None:
    """Render the atlas as its own volume objects and remove its combined volume (object,
    volume and material where unused): a scene about to be saved then renders right anywhere,
    without the render cache; the next render through Label Volumes combines again."""
    import bpy

    use_objects(root)
    obj = combined_object(root)
    if obj is None:
        return
    volume = obj.data
    mats = [m for m in volume.materials if m is not None]
    bpy.data.objects.remove(obj)
    if volume.users == 0:
        bpy.data.volumes.remove(volume)
    for material in mats:
        if material.users == 0:
            bpy.data.materials.remove(material)
    if VOLUMES_PROP in root:
        del root[VOLUMES_PROP]


def choose_volumes(root: Any, say: Say = say_nothing, scene: Any | None = None) -> Volumes:
    """Choose and set up how the atlas of ``root`` renders its volumes for the next render
    of ``scene`` (default: the first scene holding it); builds (or finds in the cache) the
    combined grids where the look changed, and under lit shading their light grid
    (:mod:`.lighting`) where the lights, clips or look changed. Says a line where the
    choice or the grids changed."""
    material = atlas_material_of(root)
    fast_lit = material is not None and materials.shading(material) == "lit"
    side = root.get(HEMISPHERE_PROP) or None  # one hemisphere: only a combined volume shows it
    least = 1 if fast_lit or side else MIN_STRUCTURES
    members, own, reason = _members(root, material, least)
    if side and own:
        raise ArgumentError(f"--hemisphere {side} shows one side through the atlas's combined "
                            f"volume, and here structures render as their own objects "
                            f"({reason})")  # fmt: skip
    if not members:
        use_objects(root)
        traced = (reason or FEW) if fast_lit and own else ""
        return _told(root, Volumes(0, len(own), reason, traced=traced), say)
    display = str(material.get(materials.COMPOSITING_PROP, "linear")) == "display"
    scene = scene or _scene_of(root)
    parts = _parts(members, display, scene)
    factor = detail_factor(scene, root)
    key = combined_key(parts, side, factor)
    path = combined_file(key, cache_root())
    built = None
    if not path.is_file():
        keep = None
        if side:
            folder = atlas_folder(root)
            keep = hemisphere_mask(folder, read_manifest(folder), side)
        try:
            built = combine_grids(parts, path, metadata={"lv_key": key}, keep=keep, factor=factor)
        except ValueError as exc:  # structures on different voxel lattices
            use_objects(root)
            return _told(root, Volumes(0, len(members) + len(own), f"not combined: {exc}"), say)
    prune_combined(path)
    lit, traced = None, ""
    if fast_lit:
        lighting = scene_lighting(scene, root)
        if isinstance(lighting, str):
            traced = lighting
        elif own:
            traced = f"{_objects(len(own))} of their own: {reason}"
        else:
            path, key, lit = lit_file(path, key, lighting)
            prune_combined(path)
    combined = materials.combined_material(f"{material.name} combined", clip_group(root))
    materials.follow_atlas_material(combined, material, light_grid=fast_lit and not traced)
    _combined_volume(root, path, key, combined)
    _switch(root, members)
    volumes = Volumes(len(members), len(own), reason, built, lit, traced, factor)
    return _told(root, volumes, say)


def _told(root: Any, volumes: Volumes, say: Say) -> Volumes:
    """Say ``volumes``' line where it differs from the last one said for this atlas."""
    line = volumes.line(build=False)
    quiet = not volumes.combined and volumes.reason in ("", FEW) and not volumes.traced
    built = volumes.built is not None or volumes.lit is not None
    if not quiet and (built or root.get(VOLUMES_PROP) != line):
        say(volumes.line())
    root[VOLUMES_PROP] = line
    return volumes


def prepare_volumes(scene: Any, say: Say = say_nothing) -> list[Volumes]:
    """:func:`choose_volumes` for every atlas in ``scene``."""
    return [choose_volumes(root, say, scene) for root in atlas_roots(scene)]


def _scene_of(root: Any) -> Any:
    import bpy

    return root.users_scene[0] if root.users_scene else bpy.data.scenes[0]

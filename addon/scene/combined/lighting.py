"""Fast lit shading for a combined volume: the scene's suns, world and clips as plain data,
and the combined file extended by its light grid (:mod:`....convert.grids.shadow`).

What it covers: sun lights (any number, with their colours and strengths) and a world of one
colour (a plain Background, as Label Volumes sets it, or a user's unlinked one), under the
atlas's clips. Other lights (point, spot, area) and textured worlds need path tracing: then
:func:`scene_lighting` says why, and the render falls back to ``lit-traced``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ....convert.grids.shadow import (
    Clip,
    LightGrid,
    Lighting,
    Sun,
    light_file,
    light_key,
    write_light_grid,
)
from ...plan.presets import BOUNCES
from ..clip import CLIP_INVERT_PROP, CLIP_KIND_PROP, clip_objects
from ..objects import world_matrix

__all__ = ["LIGHT_KEY_PROP", "lit_file", "scene_lighting"]

LIGHT_KEY_PROP = "lv_light_key"  # on the combined object: the light grid's key ("" none)


def _world_radiance(world: Any) -> tuple[float, float, float] | str:
    """The world's radiance (linear RGB), or why it is not one colour."""
    if world is None:
        return (0.0, 0.0, 0.0)
    tree = world.node_tree
    if tree is None:
        return tuple(float(c) for c in world.color)  # type: ignore[return-value]
    outputs = [
        n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output
    ]
    links = outputs[0].inputs["Surface"].links if outputs else ()
    if not links:
        return (0.0, 0.0, 0.0)
    node = links[0].from_node
    if node.bl_idname != "ShaderNodeBackground" or any(i.is_linked for i in node.inputs):
        return "the world is not one colour"
    strength = float(node.inputs["Strength"].default_value)
    return tuple(float(c) * strength for c in node.inputs["Color"].default_value[:3])  # type: ignore[return-value]


def _lights(scene: Any) -> list[Any]:
    return [
        o for o in scene.objects
        if o.type == "LIGHT" and not o.hide_render and o.data.energy > 0.0
    ]  # fmt: skip


def scene_lighting(scene: Any, root: Any) -> Lighting | str:
    """The lights of ``scene`` and the clips of the atlas ``root`` in the atlas's millimetres,
    or why fast lit shading cannot stand in for them (a reason for ``lit-traced``)."""
    # world_matrix, not matrix_world (stale after scripted edits) and not a view layer
    # update, which would load every structure's grids (3,997 cells: 1.7 GB) to evaluate them
    world = _world_radiance(scene.world)
    if isinstance(world, str):
        return world
    atlas_to_world = np.array(world_matrix(root), dtype=np.float64)
    to_atlas = np.linalg.inv(atlas_to_world)
    suns = []
    for obj in _lights(scene):
        if obj.data.type != "SUN":
            return f"{obj.data.type.lower()} lights need path tracing"
        toward = to_atlas[:3, :3] @ np.array(world_matrix(obj), dtype=np.float64)[:3, 2]
        toward /= np.linalg.norm(toward)
        energy = float(obj.data.energy)
        suns.append(Sun(tuple(float(v) for v in toward),  # type: ignore[arg-type]
                        tuple(float(c) * energy for c in obj.data.color)))  # type: ignore[arg-type]  # fmt: skip
    clips = []
    for clip in clip_objects(root):
        local = np.linalg.inv(np.array(world_matrix(clip), dtype=np.float64))
        matrix = local @ atlas_to_world
        clips.append(Clip(str(clip[CLIP_KIND_PROP]), bool(clip.get(CLIP_INVERT_PROP, False)),
                          tuple(tuple(float(v) for v in row) for row in matrix)))  # fmt: skip
    orders = 1 + int(BOUNCES[True]["volume_bounces"])
    return Lighting(tuple(suns), world, orders, tuple(clips))  # type: ignore[arg-type]


def lit_file(
    combined: Path, combined_key: str, lighting: Lighting
) -> tuple[Path, str, LightGrid | None]:
    """(the lit file, its key, what was built or None where the render cache had it): the
    combined grids of ``combined`` with their light grid under ``lighting``."""
    key = light_key(combined_key, lighting)
    path = light_file(combined, key)
    if path.is_file():
        return path, key, None
    return path, key, write_light_grid(combined, lighting, path, metadata={"lv_key": key})

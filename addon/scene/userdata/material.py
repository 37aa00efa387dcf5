"""The materials of the data drawn in the atlas: one for the points' spheres, one for the
neurons' tubes, per atlas, both clipped by the atlas's clip objects.

Both read the colour of what they shade from an attribute, so that one material serves every
colour: the points' from the instance (the Attribute node's ``INSTANCER`` type reads the point
attribute that Instance on Points hands to each sphere), the neurons' from the object's custom
property (``OBJECT``). The attribute is ``lv_color`` (scene-linear), or ``lv_color_srgb`` under
``display`` compositing, whose film is written Raw (:func:`follow_volume_look`). Per shading
point, with m the atlas's clip mask (the node group the volumes and surfaces use, so the same
planes and boxes cut, keeping the same side, moved live)::

    look   = flat: Emission(colour, strength 1); lit: Principled BSDF(base colour)
    shader = mix(Transparent, look, m)

so a sphere or tube is cut like a surface: the part a clip cuts away is not drawn, and a
sphere whose whole body is cut away is not drawn at all. The flat look under the view
transform Standard renders every sphere in its exact 8-bit colour. The materials light
nothing (``emission_sampling`` NONE): 100,000 emitting spheres would otherwise each be a light.
"""

from __future__ import annotations

import contextlib
from typing import Any

from .. import nodes as nd
from .. import volume_material as materials
from ..clip import MASK_SOCKET, clip_group

__all__ = ["KINDS", "follow_volume_look", "user_data_material"]

#: The materials' kinds and where each reads its colour from.
KINDS: dict[str, str] = {"points": "INSTANCER", "neurons": "OBJECT"}
COLOR_ATTR = materials.COLOR_PROP  # scene-linear RGB
COLOR_SRGB_ATTR = materials.COLOR_SRGB_PROP
COLOR_NODE = "Colour"
LIT_NODE = materials.LIT_NODE
CLIP_NODE = materials.CLIP_NODE


def _prop(kind: str) -> str:
    return f"lv_{kind}_material"  # on the atlas root


def _look_nodes(tree: Any, source: str) -> Any:
    """Colour, flat and lit shaders and their mix by the Lit switch; returns the mix."""
    color = nd.attribute_node(tree, COLOR_NODE, COLOR_ATTR, (-700, 0), kind=source)
    flat = nd.add_node(tree, "ShaderNodeEmission", "Flat", (-450, 100), inputs={"Strength": 1.0})
    lit_bsdf = nd.add_node(tree, "ShaderNodeBsdfPrincipled", "Lit BSDF", (-450, -150),
                           inputs={"Roughness": 0.5})  # fmt: skip
    lit = nd.add_node(tree, "ShaderNodeValue", LIT_NODE, (-450, 300), outputs={0: 0.0})
    look = nd.add_node(tree, "ShaderNodeMixShader", "Look", (-200, 0))
    nd.link_all(tree, [
        (color, "Color", flat, "Color"), (color, "Color", lit_bsdf, "Base Color"),
        (lit, 0, look, "Fac"), (flat, "Emission", look, 1), (lit_bsdf, "BSDF", look, 2),
    ])  # fmt: skip
    return look


def _build(material: Any, source: str, group: Any) -> None:
    """(Re)build ``material``: the look, cut away where the clip mask is 0."""
    tree = material.node_tree
    nd.clear(tree)
    look = _look_nodes(tree, source)
    mask = nd.add_node(tree, "ShaderNodeGroup", CLIP_NODE, (-200, 250), node_tree=group)
    clear = nd.add_node(tree, "ShaderNodeBsdfTransparent", "Cut Away", (-200, 150))
    kept = nd.add_node(tree, "ShaderNodeMixShader", "Clip", (50, 100))
    out = nd.add_node(tree, "ShaderNodeOutputMaterial", "Material Output", (300, 100),
                      target="ALL")  # fmt: skip
    nd.link_all(tree, [
        (mask, MASK_SOCKET, kept, "Fac"), (clear, "BSDF", kept, 1), (look, "Shader", kept, 2),
        (kept, "Shader", out, "Surface"),
    ])  # fmt: skip


def user_data_material(root: Any, kind: str) -> Any:
    """The atlas's material for ``kind`` (``points`` or ``neurons``), made on first use and
    kept on the root, following the atlas's shading and compositing."""
    import bpy

    material = root.get(_prop(kind))
    if material is None or material.name not in bpy.data.materials:
        linked = list(root.users_collection)  # named after the atlas
        material = bpy.data.materials.new(f"{linked[0].name if linked else root.name} {kind}")
        _build(material, KINDS[kind], clip_group(root))
        root[_prop(kind)] = material
        with contextlib.suppress(AttributeError, TypeError):
            material.cycles.emission_sampling = "NONE"  # flat spheres light nothing
    follow_volume_look(root)
    return material


def follow_volume_look(root: Any) -> None:
    """Give the atlas's points and neuron materials the shading (flat or lit) and
    compositing of its volume material: value changes, no rebuild."""
    from ..objects import atlas_material_of

    volume = atlas_material_of(root)
    for kind in KINDS:
        material = root.get(_prop(kind))
        if volume is None or material is None or material.node_tree is None:
            continue
        tree = material.node_tree
        if tree.nodes[CLIP_NODE].node_tree is None:
            tree.nodes[CLIP_NODE].node_tree = clip_group(root)
        lit = 1.0 if materials.shading(volume) != "emission" else 0.0
        if tree.nodes[LIT_NODE].outputs[0].default_value != lit:
            tree.nodes[LIT_NODE].outputs[0].default_value = lit
        display = volume.get(materials.COMPOSITING_PROP, "linear") == "display"
        wanted = COLOR_SRGB_ATTR if display else COLOR_ATTR
        if tree.nodes[COLOR_NODE].attribute_name != wanted:
            tree.nodes[COLOR_NODE].attribute_name = wanted

"""The surface material: one shared Principled BSDF / emission material per atlas for its meshes.

Like the volume material (:mod:`.volume_material`) it reads everything per structure from the
*object's* custom properties through Attribute nodes, so editing a surface is setting a
property, never a rebuild:

- ``lv_color`` (or ``lv_color_srgb`` under ``display`` compositing), the colour;
- ``lv_surface_alpha`` the surface's opacity (0..1, one layer);
- ``lv_clipped`` 1.0 = cut by the atlas's clip objects, 0.0 = exempt.

Per shading point, with m the atlas's clip mask (the same node group the volumes use, so the
same planes and boxes cut both, keeping the same side)::

    coverage = lv_surface_alpha * mix(1, m, lv_clipped) * face
    face     = 1 on front faces; on back faces 1 only for an opaque surface (alpha = 1)
    shader   = mix(Transparent BSDF, look, coverage)
    look     = flat: Emission(colour, strength 1); lit: Principled BSDF(base colour)

A translucent surface is one layer (its back faces are not drawn), so at alpha a over a
background B the pixel is a C + (1 - a) B exactly, in linear light (or on display values
under ``display`` compositing, as the volumes blend); an opaque surface shows its inside where
a clip opens it, a flat cross-section in the flat look. The flat look is emission with
strength 1: under the view transform Standard (the volumes' render settings) an opaque
surface renders as its table colour.
"""

from __future__ import annotations

import contextlib
from typing import Any

from . import nodes as nd
from . import volume_material as materials
from .clip import MASK_SOCKET, clip_group

SURFACE_ALPHA_PROP = "lv_surface_alpha"
MATERIAL_PROP = "lv_surface_material"  # on the atlas root: its surface material
LIT_NODE = materials.LIT_NODE
COLOR_NODE = "Structure Color"
CLIP_NODE = materials.CLIP_NODE


def _build(material: Any, group: Any) -> None:
    """(Re)build the node tree of the surface ``material`` clipping with ``group``."""
    tree = material.node_tree
    nd.clear(tree)
    add = nd.add_node

    color = nd.attribute_node(tree, COLOR_NODE, materials.COLOR_PROP, (-900, -300))
    alpha = nd.attribute_node(tree, "Surface Alpha", SURFACE_ALPHA_PROP, (-900, 300))
    clipped = nd.attribute_node(tree, "Structure Clipped", materials.CLIPPED_PROP, (-900, 0))
    lit = add(tree, "ShaderNodeValue", LIT_NODE, (-900, -550), outputs={0: 0.0})
    mask = add(tree, "ShaderNodeGroup", CLIP_NODE, (-900, 150), node_tree=group)
    clip_f = add(tree, "ShaderNodeMix", "Clip Factor", (-700, 100), data_type="FLOAT",
                 inputs={"A": 1.0, "B": 1.0})  # fmt: skip
    geometry = add(tree, "ShaderNodeNewGeometry", "Geometry", (-900, 550))
    opaque = nd.math_node(tree, "Opaque", "GREATER_THAN", (-700, 400), Value_001=0.999)
    front = nd.math_node(tree, "Front", "SUBTRACT", (-700, 600), Value=1.0)
    face = nd.math_node(tree, "Face", "MAXIMUM", (-500, 500))
    covered = nd.math_node(tree, "Alpha x Clip", "MULTIPLY", (-500, 250))
    coverage = nd.math_node(tree, "Coverage", "MULTIPLY", (-300, 300))
    flat = add(tree, "ShaderNodeEmission", "Flat", (-500, -200), inputs={"Strength": 1.0})
    bsdf = add(tree, "ShaderNodeBsdfPrincipled", "Lit BSDF", (-500, -450),
               inputs={"Roughness": 0.5})  # fmt: skip
    look = add(tree, "ShaderNodeMixShader", "Look", (-100, -250))
    clear_bsdf = add(tree, "ShaderNodeBsdfTransparent", "Transparent", (-100, 100))
    mix = add(tree, "ShaderNodeMixShader", "Coverage Mix", (150, 0))
    out = add(tree, "ShaderNodeOutputMaterial", "Material Output", (400, 0), target="ALL")
    nd.link_all(
        tree,
        [
            (clipped, "Fac", clip_f, "Factor"),
            (mask, MASK_SOCKET, clip_f, "B"),
            (alpha, "Fac", opaque, "Value"),
            (geometry, "Backfacing", front, "Value_001"),
            (front, "Value", face, "Value"),
            (opaque, "Value", face, "Value_001"),
            (alpha, "Fac", covered, "Value"),
            (clip_f, "Result", covered, "Value_001"),
            (covered, "Value", coverage, "Value"),
            (face, "Value", coverage, "Value_001"),
            (color, "Color", flat, "Color"),
            (color, "Color", bsdf, "Base Color"),
            (lit, 0, look, "Fac"),
            (flat, "Emission", look, 1),
            (bsdf, "BSDF", look, 2),
            (coverage, "Value", mix, "Fac"),
            (clear_bsdf, "BSDF", mix, 1),
            (look, "Shader", mix, 2),
            (mix, "Shader", out, "Surface"),
        ],
    )


def surface_material(root: Any, name: str | None = None) -> Any:
    """The atlas's shared surface material (created on first use, stored on the root), in the
    shading and compositing of the atlas's volume material."""
    import bpy

    material = root.get(MATERIAL_PROP)
    if material is None or material.name not in bpy.data.materials:
        material = bpy.data.materials.new(name or f"{root.name} surfaces")
        _build(material, clip_group(root))
        root[MATERIAL_PROP] = material
        with contextlib.suppress(AttributeError, TypeError):
            material.cycles.emission_sampling = "NONE"  # flat surfaces light nothing
        with contextlib.suppress(AttributeError, TypeError):
            material.surface_render_method = "BLENDED"  # EEVEE; Cycles needs nothing
    follow_volume_look(root)
    return material


def follow_volume_look(root: Any) -> None:
    """Give the surface material the shading (flat or lit) and compositing of the atlas's
    volume material: two value changes, no rebuild."""
    from .objects import atlas_material_of

    material = root.get(MATERIAL_PROP)
    volume = atlas_material_of(root)
    if material is None or volume is None or material.node_tree is None:
        return
    tree = material.node_tree
    if CLIP_NODE in tree.nodes and tree.nodes[CLIP_NODE].node_tree is None:
        tree.nodes[CLIP_NODE].node_tree = clip_group(root)
    lit = materials.shading(volume) == "lit"
    node = tree.nodes[LIT_NODE].outputs[0]
    if node.default_value != (1.0 if lit else 0.0):
        node.default_value = 1.0 if lit else 0.0
    display = volume.get(materials.COMPOSITING_PROP, "linear") == "display"
    wanted = materials.COLOR_SRGB_PROP if display else materials.COLOR_PROP
    if tree.nodes[COLOR_NODE].attribute_name != wanted:
        tree.nodes[COLOR_NODE].attribute_name = wanted

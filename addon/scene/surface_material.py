"""The surface material: one shared Principled BSDF / emission material per atlas for its meshes.

Like the volume material (:mod:`.volume_material`) it reads everything per structure from the
*object's* custom properties through Attribute nodes, so editing a surface is setting a
property, never a rebuild:

- ``lv_color`` (or ``lv_color_srgb`` under ``display`` compositing), the colour;
- ``lv_surface_alpha`` the surface's opacity (0..1, one layer);
- ``lv_clipped`` 1.0 = cut by the atlas's clip objects, 0.0 = exempt.

Per shading point, with m the atlas's clip mask (the same node group the volumes use, so the
same planes and boxes cut both, keeping the same side)::

    kept     = mix(1, m, lv_clipped)
    coverage = lv_surface_alpha * kept * face
    face     = 1 on front faces; on back faces 1 for an opaque surface (alpha = 1), or where
               the camera ray has crossed no kept surface yet (first)
    first    = Transparent Depth = 0 on a camera ray (no diffuse or glossy bounce, not shadow)
    shader   = mix(clear, look, coverage)
    clear    = Refraction BSDF of IOR 1 (straight on) where cut away (kept = 0) on all but
               shadow rays, else Transparent BSDF
    look     = flat: Emission(colour, strength 1); lit: Principled BSDF(base colour)

A translucent surface is one layer per crossing: where a ray enters a structure, through its
front face, that face is drawn and the back face it leaves by is not, so at alpha a over a
background B the pixel is a C + (1 - a) B exactly, in linear light (or on display values
under ``display`` compositing, as the volumes blend). Where a clip has cut the front face away
and the camera looks in through the cut, the ray enters the structure through the opening,
crossing no surface: the back face it meets first is then the layer (the far side's inner
face). The shader knows this from the path: cut-away faces are passed through by a
transmission bounce, kept ones by transparency, so Cycles' transparent depth counts only kept
faces, and a back face with none before it is the first kept face of the ray: its structure
was entered through the cut (or the camera is inside it). Renders with surfaces therefore get
transmission bounces and a transparent film that lets those through
(:func:`..surfaces.prepare_scene`). Limitation: a kept surface in front of the cut (an exempt
structure, the near part of an inverted box) counts, and hides the inner faces behind it.
An opaque surface shows its inside where a clip opens it, a flat cross-section in the flat
look. The flat look is emission with strength 1: under the view transform Standard (the
volumes' render settings) an opaque surface renders as its table colour.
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
PATH_NODE = "Light Path"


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
    kept = add(tree, "ShaderNodeMix", "Clip Factor", (-700, 100), data_type="FLOAT",
               inputs={"A": 1.0, "B": 1.0})  # fmt: skip
    face = _face_nodes(tree, alpha)
    covered = nd.math_node(tree, "Alpha x Clip", "MULTIPLY", (-500, 250))
    coverage = nd.math_node(tree, "Coverage", "MULTIPLY", (-300, 300))
    flat = add(tree, "ShaderNodeEmission", "Flat", (-500, -200), inputs={"Strength": 1.0})
    bsdf = add(tree, "ShaderNodeBsdfPrincipled", "Lit BSDF", (-500, -450),
               inputs={"Roughness": 0.5})  # fmt: skip
    look = add(tree, "ShaderNodeMixShader", "Look", (-100, -250))
    clear = _clear_nodes(tree, kept)
    mix = add(tree, "ShaderNodeMixShader", "Coverage Mix", (150, 0))
    out = add(tree, "ShaderNodeOutputMaterial", "Material Output", (400, 0), target="ALL")
    nd.link_all(
        tree,
        [
            (clipped, "Fac", kept, "Factor"),
            (mask, MASK_SOCKET, kept, "B"),
            (alpha, "Fac", covered, "Value"),
            (kept, "Result", covered, "Value_001"),
            (covered, "Value", coverage, "Value"),
            (face, "Value", coverage, "Value_001"),
            (color, "Color", flat, "Color"),
            (color, "Color", bsdf, "Base Color"),
            (lit, 0, look, "Fac"),
            (flat, "Emission", look, 1),
            (bsdf, "BSDF", look, 2),
            (coverage, "Value", mix, "Fac"),
            (clear, "Shader", mix, 1),
            (look, "Shader", mix, 2),
            (mix, "Shader", out, "Surface"),
        ],
    )


def _face_nodes(tree: Any, alpha: Any) -> Any:
    """The nodes of ``face`` (see the module docstring); returns the node giving it."""
    geometry = nd.add_node(tree, "ShaderNodeNewGeometry", "Geometry", (-1100, 650))
    path = nd.add_node(tree, "ShaderNodeLightPath", PATH_NODE, (-1100, 950))
    front = nd.math_node(tree, "Front", "SUBTRACT", (-900, 650), Value=1.0)
    opaque = nd.math_node(tree, "Opaque", "GREATER_THAN", (-900, 450), Value_001=0.999)
    none_kept = nd.math_node(tree, "No Kept Face Before", "LESS_THAN", (-900, 1050),
                             Value_001=0.5)  # fmt: skip
    bounced = nd.math_node(tree, "Bounces", "ADD", (-900, 900))
    unbounced = nd.math_node(tree, "Camera Path", "LESS_THAN", (-700, 900), Value_001=0.5)
    not_shadow = nd.math_node(tree, "Not Shadow", "SUBTRACT", (-700, 750), Value=1.0)
    first_path = nd.math_node(tree, "Camera Light Path", "MULTIPLY", (-500, 900))
    first = nd.math_node(tree, "First Kept Face", "MULTIPLY", (-500, 1050))
    drawn = nd.math_node(tree, "Front Or First", "MAXIMUM", (-300, 700))
    face = nd.math_node(tree, "Face", "MAXIMUM", (-300, 500))
    nd.link_all(
        tree,
        [
            (geometry, "Backfacing", front, "Value_001"),
            (alpha, "Fac", opaque, "Value"),
            (path, "Transparent Depth", none_kept, "Value"),
            (path, "Diffuse Depth", bounced, 0),
            (path, "Glossy Depth", bounced, 1),
            (bounced, "Value", unbounced, "Value"),
            (path, "Is Shadow Ray", not_shadow, "Value_001"),
            (unbounced, "Value", first_path, 0),
            (not_shadow, "Value", first_path, 1),
            (none_kept, "Value", first, 0),
            (first_path, "Value", first, 1),
            (front, "Value", drawn, 0),
            (first, "Value", drawn, 1),
            (drawn, "Value", face, 0),
            (opaque, "Value", face, 1),
        ],
    )
    return face


def _clear_nodes(tree: Any, kept: Any) -> Any:
    """The nodes of ``clear``: a straight-on transmission where cut away (not on shadow rays,
    which pass cut-away faces as transparent), else transparency; returns its Mix Shader."""
    cut = nd.math_node(tree, "Cut Away", "SUBTRACT", (-500, 100), Value=1.0)
    passing = nd.math_node(tree, "Pass Through", "MULTIPLY", (-300, 100))
    transparent = nd.add_node(tree, "ShaderNodeBsdfTransparent", "Transparent", (-300, -50))
    through = nd.add_node(tree, "ShaderNodeBsdfRefraction", "Straight On", (-300, -100),
                          distribution="GGX", inputs={"IOR": 1.0, "Roughness": 0.0})  # fmt: skip
    clear = nd.add_node(tree, "ShaderNodeMixShader", "Clear", (-100, 50))
    nd.link_all(
        tree,
        [
            (kept, "Result", cut, "Value_001"),
            (cut, "Value", passing, 0),
            (tree.nodes["Not Shadow"], "Value", passing, 1),
            (passing, "Value", clear, "Fac"),
            (transparent, "BSDF", clear, 1),
            (through, "BSDF", clear, 2),
        ],
    )
    return clear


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
    lit = materials.shading(volume) != "emission"
    node = tree.nodes[LIT_NODE].outputs[0]
    if node.default_value != (1.0 if lit else 0.0):
        node.default_value = 1.0 if lit else 0.0
    display = volume.get(materials.COMPOSITING_PROP, "linear") == "display"
    wanted = materials.COLOR_SRGB_PROP if display else materials.COLOR_PROP
    if tree.nodes[COLOR_NODE].attribute_name != wanted:
        tree.nodes[COLOR_NODE].attribute_name = wanted

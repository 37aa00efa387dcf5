"""The transfer-function material: one shared volume material per atlas.

Every structure is a Volume object whose grid ``density`` (0..1) lives in world millimetres
(``volume.render.space == 'OBJECT'``, so extinction is per mm). The material reads everything
that differs between structures from the *object's* custom properties through Attribute nodes
of type 'OBJECT', so editing a structure's look is setting a property, never a rebuild:

- ``lv_color``      scene-linear RGB (3 floats), the emission colour / albedo;
- ``lv_extinction`` sigma per mm (see :mod:`..plan.transfer`);
- ``lv_clipped``    1.0 = cut by the atlas's clip objects, 0.0 = exempt.

For the UI the sRGB colour, opacity and unit distance are kept too (``lv_color_srgb``,
``lv_alpha``, ``lv_unit_distance_mm``); the shader never reads them.

Per shading point, with d the density grid, m the clip mask and e the edge factor::

    ext = lv_extinction * d * mix(1, m, lv_clipped) * e
    Principled Volume: Density = ext (no density attribute), Absorption Color = black,
      emission mode: Color = black,   Emission Color = lv_color, Emission Strength = ext
      lit mode:      Color = lv_color, Emission Strength = 0

Principled Volume with Absorption Color black has extinction = Density in both modes (Color
only splits it into scattering and absorption), and emission is *not* multiplied by density, so
Emission Strength = ext makes the emission-absorption integral exact: a uniform slab of length
L transmits exp(-sigma L) and emits C (1 - exp(-sigma L)) (measured in tests/test_materials.py:
a 40 mm cube of 1 mm voxels at alpha 0.05 / mm renders as an effective 40.06 mm with unbiased
Cycles, 64 spp, 5.6 s, and 39.45 mm with biased ray marching, 4 spp, 0.03 s at 48 px: 1.4/255
in sRGB, from ray marching across the 1-voxel linear-interpolation ramps at the faces).

Edge emphasis (atlas-wide strength s in 0..1, off by default) replaces the seed's gradient
opacity. A shader cannot sample neighbouring voxels, but the converter's grids are smoothed
indicators: across a boundary d goes 1 -> 0 monotonically, and for a Gaussian-smoothed edge
|grad d| is a monotone function of 4 d (1 - d) (both peak at d = 1/2, the surface, and vanish
inside and outside). So the edge factor is e = mix(1, 4 d (1 - d), s): at s = 1 interiors
(d = 1) become transparent and only a shell around each boundary remains, at s = 0 nothing
changes. (Blender 5.0 also has a geometry-nodes Grid Gradient node; a modifier computing a
true |grad d| grid per structure is possible but costs memory and evaluation time per object
and is not needed for the monotone profile above.)
"""

from __future__ import annotations

from typing import Any

from ...convert.grids.combine import (
    EMISSION_EXEMPT_GRID,
    EMISSION_GRID,
    EXTINCTION_EXEMPT_GRID,
    EXTINCTION_GRID,
    channel_grids,
)
from ...convert.grids.shadow import LIGHT_GRID
from ...convert.manifest import GRID_NAME
from ..plan.looks import COMPOSITING_MODES, SHADING_MODES
from . import nodes as nd
from .clip import MASK_SOCKET, clip_group

COLOR_PROP = "lv_color"
EXTINCTION_PROP = "lv_extinction"
CLIPPED_PROP = "lv_clipped"
COLOR_SRGB_PROP = "lv_color_srgb"
ALPHA_PROP = "lv_alpha"
UNIT_DISTANCE_PROP = "lv_unit_distance_mm"

SHADING_PROP = "lv_shading"
EDGE_PROP = "lv_edge_strength"


LIT_NODE = "Lit"
#: On the combined material: 1 where the emission is lit by the combined file's light grid.
SHADOWED_NODE = "Shadowed"
EDGE_NODE = "Edge Strength"
CLIP_NODE = "Clip Mask"


def _build(material: Any, clip_group: Any | None) -> None:
    """(Re)build the node tree of ``material``; values come from custom properties."""
    tree = material.node_tree
    nd.clear(tree)
    add = nd.add_node

    density = nd.attribute_node(tree, "Density", GRID_NAME, (-1200, 300), "GEOMETRY")
    color = nd.attribute_node(tree, "Structure Color", COLOR_PROP, (-1200, -300))
    sigma = nd.attribute_node(tree, "Structure Extinction", EXTINCTION_PROP, (-1200, 550))
    clipped = nd.attribute_node(tree, "Structure Clipped", CLIPPED_PROP, (-1200, 0))
    lit = add(tree, "ShaderNodeValue", LIT_NODE, (-1200, -550), outputs={0: 0.0})
    edge_s = add(tree, "ShaderNodeValue", EDGE_NODE, (-1200, 800), outputs={0: 0.0})

    # Clip factor mix(1, mask, lv_clipped).
    add(tree, "ShaderNodeGroup", CLIP_NODE, (-1000, 100))
    clip_f = add(tree, "ShaderNodeMix", "Clip Factor", (-800, 100), data_type="FLOAT",
                 inputs={"A": 1.0, "B": 1.0})  # fmt: skip

    # Edge factor mix(1, 4 d (1 - d), s).
    one_minus_d = nd.math_node(tree, "Edge 1 - d", "SUBTRACT", (-1000, 700), Value=1.0)
    d_1_d = nd.math_node(tree, "Edge d(1 - d)", "MULTIPLY", (-800, 700))
    profile = nd.math_node(tree, "Edge Profile", "MULTIPLY", (-600, 700), Value_001=4.0)
    edge_f = add(tree, "ShaderNodeMix", "Edge Factor", (-400, 700), data_type="FLOAT",
                 inputs={"A": 1.0})  # fmt: skip

    # ext = sigma * d * clip * edge.
    ext_d = nd.math_node(tree, "Extinction x Density", "MULTIPLY", (-600, 450))
    ext_c = nd.math_node(tree, "x Clip", "MULTIPLY", (-400, 350))
    ext = nd.math_node(tree, "Extinction", "MULTIPLY", (-200, 350))

    # Mode switch: albedo = lit ? colour : black; emission strength = ext * (1 - lit).
    albedo = add(tree, "ShaderNodeMix", "Albedo", (-400, -300), data_type="RGBA",
                 inputs={"A": (0.0, 0.0, 0.0, 1.0)})  # fmt: skip
    emit_w = nd.math_node(tree, "Emission Weight", "SUBTRACT", (-800, -550), Value=1.0)
    emit = nd.math_node(tree, "Emission Strength", "MULTIPLY", (-200, -100))

    vol = add(tree, "ShaderNodeVolumePrincipled", "Principled Volume", (100, 0),
              inputs={"Density Attribute": "", "Absorption Color": (0.0, 0.0, 0.0, 1.0),
                      "Anisotropy": 0.0})  # fmt: skip
    out = add(tree, "ShaderNodeOutputMaterial", "Material Output", (400, 0), target="ALL")

    if clip_group is not None:
        use_clip_group(material, clip_group)
    nd.link_all(
        tree,
        [
            (clipped, "Fac", clip_f, "Factor"),
            (density, "Fac", one_minus_d, "Value_001"),
            (density, "Fac", d_1_d, "Value"),
            (one_minus_d, "Value", d_1_d, "Value_001"),
            (d_1_d, "Value", profile, "Value"),
            (profile, "Value", edge_f, "B"),
            (edge_s, 0, edge_f, "Factor"),
            (sigma, "Fac", ext_d, "Value"),
            (density, "Fac", ext_d, "Value_001"),
            (ext_d, "Value", ext_c, "Value"),
            (clip_f, "Result", ext_c, "Value_001"),
            (ext_c, "Value", ext, "Value"),
            (edge_f, "Result", ext, "Value_001"),
            (lit, 0, albedo, "Factor"),
            (color, "Color", albedo, "B"),
            (lit, 0, emit_w, "Value_001"),
            (ext, "Value", emit, "Value"),
            (emit_w, "Value", emit, "Value_001"),
            (albedo, "Result", vol, "Color"),
            (ext, "Value", vol, "Density"),
            (color, "Color", vol, "Emission Color"),
            (emit, "Value", vol, "Emission Strength"),
            (vol, "Volume", out, "Volume"),
        ],
    )


def atlas_material(name: str = "Label Volumes", root: Any | None = None) -> Any:
    """The atlas's shared transfer-function material, created (or fetched by ``name``).

    With ``root`` (the atlas root empty) the material's clip mask node uses that atlas's clip
    group (see :mod:`.clip`); without, the mask node is left empty and clipping is off until
    :func:`use_clip_group` is called. New materials start in emission mode, edge emphasis off,
    linear volume interpolation.
    """
    import bpy

    material = bpy.data.materials.get(name)
    group = None
    if root is not None:
        group = clip_group(root)
    if material is None:
        material = bpy.data.materials.new(name)
        material[SHADING_PROP] = "emission"
        material[EDGE_PROP] = 0.0
        _build(material, group)
    elif group is not None:
        use_clip_group(material, group)
    material.cycles.volume_interpolation = "LINEAR"
    set_shading(material, material.get(SHADING_PROP, "emission"))
    set_edge_emphasis(material, float(material.get(EDGE_PROP, 0.0)))
    return material


def rebuild(material: Any) -> None:
    """Rebuild ``material``'s node tree (keeps its clip group, mode and edge strength)."""
    node = material.node_tree.nodes.get(CLIP_NODE)
    group = node.node_tree if node is not None else None
    _build(material, group)
    set_shading(material, material.get(SHADING_PROP, "emission"))
    set_edge_emphasis(material, float(material.get(EDGE_PROP, 0.0)))


def use_clip_group(material: Any, group: Any) -> None:
    """Make ``material`` clip with ``group`` (an atlas's clip node group)."""
    tree = material.node_tree
    if CLIP_NODE not in tree.nodes:
        rebuild(material)
    node = tree.nodes[CLIP_NODE]
    node.node_tree = group
    nd.link(tree, node, MASK_SOCKET, tree.nodes["Clip Factor"], "B")


def set_shading(material: Any, mode: str) -> None:
    """Switch the whole atlas between ``"emission"`` (VTK shading off), ``"lit"`` and
    ``"lit-traced"``.

    emission: colour is emitted, light is only absorbed, lights and world do not matter.
    lit-traced: colour is the scattering albedo, no emission, lit by lights and world with
    shadows, path-traced. lit: the same look rendered as emission-absorption from the light
    each voxel receives (the combined volume's light grid, :mod:`....convert.grids.shadow`);
    a structure's own object, which has no light grid, scatters as under lit-traced.
    """
    if mode not in SHADING_MODES:
        raise ValueError(f"shading mode must be one of {SHADING_MODES}, got {mode!r}")
    material[SHADING_PROP] = mode
    scatters = 0.0 if mode == "emission" else 1.0
    material.node_tree.nodes[LIT_NODE].outputs[0].default_value = scatters


COMPOSITING_PROP = "lv_compositing"


def set_compositing(material: Any, mode: str) -> None:
    """Blend colours in ``"linear"`` light (physically right, the default) or on ``"display"``
    values as VTK 5 did (its pictures are darker where structures are semi-transparent).

    ``display`` makes the shader read the structure's sRGB colour as is; the render settings
    then write the film without the sRGB curve (view transform Raw, see
    :func:`..render.settings.configure_render`), so the 0..1 numbers VTK blended are blended here.
    """
    if mode not in COMPOSITING_MODES:
        raise ValueError(f"compositing must be one of {COMPOSITING_MODES}, got {mode!r}")
    material[COMPOSITING_PROP] = mode
    node = material.node_tree.nodes["Structure Color"]
    node.attribute_name = COLOR_SRGB_PROP if mode == "display" else COLOR_PROP


def shading(material: Any) -> str:
    """The material's current shading mode."""
    return str(material.get(SHADING_PROP, "emission"))


def set_edge_emphasis(material: Any, strength: float) -> None:
    """Set the atlas-wide edge emphasis in [0, 1] (0 = off): interiors fade, boundaries stay."""
    strength = float(strength)
    if not 0.0 <= strength <= 1.0:
        raise ValueError(f"edge emphasis must be in [0, 1], got {strength}")
    material[EDGE_PROP] = strength
    material.node_tree.nodes[EDGE_NODE].outputs[0].default_value = strength


def assign_material(obj: Any, material: Any) -> None:
    """Give the volume object ``obj`` the atlas material (its only slot)."""
    mats = obj.data.materials
    if len(mats) == 0:
        mats.append(material)
    else:
        mats[0] = material
        while len(mats) > 1:
            mats.pop()


# --- the combined volume's material ---------------------------------------------------------


def _emission_grids(tree: Any, label: str, emission: str, y: float) -> Any:
    """A Combine XYZ node of the three float grids of ``emission`` (its RGB, per mm)."""
    node = nd.add_node(tree, "ShaderNodeCombineXYZ", label, (-1000, y))
    for n, (grid, socket) in enumerate(zip(channel_grids(emission), "XYZ", strict=True)):
        channel = nd.attribute_node(tree, f"{label} {'RGB'[n]}", grid, (-1200, y - 60 * n),
                                    "GEOMETRY")  # fmt: skip
        nd.link(tree, channel, "Fac", node, socket)
    return node


def _build_combined(material: Any, clip_group: Any) -> None:
    """(Re)build the combined volume's node tree: the structures' physics, fed by the summed
    grids instead of one structure's properties.

    With E, S the clipped structures' extinction and emission grids, E', S' the exempt ones'
    and m the clip mask: ext = E m + E', emission = S m + S'. Emission mode: Volume Absorption
    of ext (colour black) plus Emission of colour emission, strength 1, which is what the
    structures' material gives summed over them (Principled Volume with black colours does
    exactly this); lit-traced: Principled Volume of Density ext and scattering Color
    emission / ext (0 where ext is 0). A Mix Shader picks the mode from the Lit value, which
    Cycles folds away: only the chosen branch is evaluated, the emission one without a
    division. Fast lit is the emission branch with emission times the light grid (the light
    each voxel receives, :mod:`....convert.grids.shadow`), switched on by the Shadowed value.
    """
    tree = material.node_tree
    nd.clear(tree)
    add = nd.add_node
    light = nd.attribute_node(tree, "Light Grid", LIGHT_GRID, (-1000, -150), "GEOMETRY")
    shadowed = add(tree, "ShaderNodeValue", SHADOWED_NODE, (-1000, -350), outputs={0: 0.0})
    ext_c = nd.attribute_node(tree, "Extinction Grid", EXTINCTION_GRID, (-1000, 500), "GEOMETRY")
    ext_u = nd.attribute_node(tree, "Extinction Exempt Grid", EXTINCTION_EXEMPT_GRID,
                              (-1000, 350), "GEOMETRY")  # fmt: skip
    emit_c = _emission_grids(tree, "Emission Grid", EMISSION_GRID, 200)
    emit_u = _emission_grids(tree, "Emission Exempt Grid", EMISSION_EXEMPT_GRID, 0)
    clip = add(tree, "ShaderNodeGroup", CLIP_NODE, (-1000, 700), node_tree=clip_group)
    lit = add(tree, "ShaderNodeValue", LIT_NODE, (-400, 600), outputs={0: 0.0})
    ext = nd.math_node(tree, "Extinction", "MULTIPLY_ADD", (-700, 500))
    emit = add(tree, "ShaderNodeVectorMath", "Emission", (-700, 150), operation="MULTIPLY_ADD")
    received = add(tree, "ShaderNodeMix", "Light Received", (-700, -150), data_type="VECTOR",
                   inputs={"A": (1.0, 1.0, 1.0)})  # fmt: skip
    lit_emit = add(tree, "ShaderNodeVectorMath", "Lit Emission", (-450, 150), operation="MULTIPLY")
    albedo = add(tree, "ShaderNodeVectorMath", "Albedo", (-450, -100), operation="DIVIDE")
    absorb = add(tree, "ShaderNodeVolumeAbsorption", "Absorption", (-200, 450),
                 inputs={"Color": (0.0, 0.0, 0.0, 1.0)})  # fmt: skip
    glow = add(tree, "ShaderNodeEmission", "Emission Shader", (-200, 250), inputs={"Strength": 1.0})
    emission = add(tree, "ShaderNodeAddShader", "Emission-Absorption", (0, 350))
    vol = add(tree, "ShaderNodeVolumePrincipled", "Principled Volume", (-200, -100),
              inputs={"Density Attribute": "", "Absorption Color": (0.0, 0.0, 0.0, 1.0),
                      "Anisotropy": 0.0, "Emission Strength": 0.0})  # fmt: skip
    mode = add(tree, "ShaderNodeMixShader", "Mode", (200, 200))
    out = add(tree, "ShaderNodeOutputMaterial", "Material Output", (400, 200), target="ALL")
    nd.link_all(
        tree,
        [
            (ext_c, "Fac", ext, 0),
            (clip, MASK_SOCKET, ext, 1),
            (ext_u, "Fac", ext, 2),
            (emit_c, "Vector", emit, 0),
            (clip, MASK_SOCKET, emit, 1),
            (emit_u, "Vector", emit, 2),
            (ext, "Value", absorb, "Density"),
            (shadowed, 0, received, "Factor"),
            (light, "Vector", received, "B"),
            (emit, "Vector", lit_emit, 0),
            (received, "Result", lit_emit, 1),
            (lit_emit, "Vector", glow, "Color"),
            (absorb, "Volume", emission, 0),
            (glow, "Emission", emission, 1),
            (emit, "Vector", albedo, 0),
            (ext, "Value", albedo, 1),
            (ext, "Value", vol, "Density"),
            (albedo, "Vector", vol, "Color"),
            (lit, 0, mode, "Fac"),
            (emission, "Shader", mode, 1),
            (vol, "Volume", mode, 2),
            (mode, "Shader", out, "Volume"),
        ],
    )


def combined_material(name: str, clip_group: Any) -> Any:
    """The material of an atlas's combined volume (created, or fetched by ``name``), clipping
    with the atlas's ``clip_group``; linear interpolation like the structures' material."""
    import bpy

    material = bpy.data.materials.get(name)
    if material is None:
        material = bpy.data.materials.new(name)
        _build_combined(material, clip_group)
    elif None in (material.node_tree.nodes.get(n) for n in (CLIP_NODE, SHADOWED_NODE)):
        _build_combined(material, clip_group)
    node = material.node_tree.nodes[CLIP_NODE]
    if node.node_tree != clip_group:
        node.node_tree = clip_group
        nodes = material.node_tree.nodes
        ext, emit = nodes["Extinction"], nodes["Emission"]
        nd.link(material.node_tree, node, MASK_SOCKET, ext, 1)
        nd.link(material.node_tree, node, MASK_SOCKET, emit, 1)
    material.cycles.volume_interpolation = "LINEAR"
    return material


def follow_atlas_material(combined: Any, atlas_material: Any, *, light_grid: bool) -> None:
    """Give the combined volume's material the atlas material's shading: emission; lit as
    emission times the light grid where the combined file has one (``light_grid``), else
    path-traced scattering (lit-traced, and lit where no light grid could be made)."""
    mode = shading(atlas_material)
    combined[SHADING_PROP] = mode
    nodes = combined.node_tree.nodes
    fast = mode == "lit" and light_grid
    nodes[LIT_NODE].outputs[0].default_value = 0.0 if mode == "emission" or fast else 1.0
    nodes[SHADOWED_NODE].outputs[0].default_value = 1.0 if fast else 0.0

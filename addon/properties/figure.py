"""The panel's figure settings (``Scene.label_volumes.figure``): the overlays drawn on the
panel's renders, as the command line's ``--scale-bar``, ``--legend``, ``--axes``, ``--svg``
and ``--overlay-color`` draw them (see :mod:`..image.overlays`)."""

from __future__ import annotations

from typing import Any

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, StringProperty

from ..plan.jobs import OVERLAY_CORNERS

__all__ = ["LabelVolumesFigureSettings", "figure_values"]

_CORNER_ITEMS = [(c, c.replace("-", " ").title(), f"In the image's {c} corner")
                 for c in OVERLAY_CORNERS]  # fmt: skip


def _corner(default: str) -> Any:
    return EnumProperty(name="Corner", items=_CORNER_ITEMS, default=default)


class LabelVolumesFigureSettings(bpy.types.PropertyGroup):
    """Overlays on the panel's renders."""

    scale_bar: BoolProperty(
        name="Scale Bar", default=False,
        description="A scale bar (true at the focal point's depth; exact when orthographic)",
    )  # fmt: skip
    scale_bar_mm: FloatProperty(
        name="Length", description="The bar's length in mm (0: a round length near a fifth "
        "of the width)", min=0.0, soft_max=100.0, default=0.0, unit="NONE",
    )  # fmt: skip
    scale_bar_corner: _corner("bottom-right")
    legend: BoolProperty(name="Legend", description="A swatch and name for each visible "
                         "structure", default=False)  # fmt: skip
    legend_selector: StringProperty(
        name="Structures", description="Only those these selectors pick (comma-separated; a "
        "group by its name); empty: every visible structure", default="",
    )  # fmt: skip
    legend_corner: _corner("top-right")
    axes: BoolProperty(name="Axes", description="An orientation triad with anatomical "
                       "letters (R/L, A/P, S/I)", default=False)  # fmt: skip
    axes_corner: _corner("bottom-left")
    svg: BoolProperty(name="SVG", description="Also write the overlays as an SVG beside the "
                      "image, the render embedded (editable in Inkscape or Illustrator)",
                      default=False)  # fmt: skip
    own_color: BoolProperty(name="Own Colour", description="The overlays in a colour of your "
                            "choice (otherwise black or white, by the background)",
                            default=False)  # fmt: skip
    color: FloatVectorProperty(name="Colour", subtype="COLOR_GAMMA", size=3, min=0.0, max=1.0,
                               default=(0.0, 0.0, 0.0))  # fmt: skip


def figure_values(figure: Any) -> dict[str, Any]:
    """The settings as job option values (:data:`..plan.values.KEYS`), those that are off
    left out."""
    values: dict[str, Any] = {}
    if figure.scale_bar:
        values["scale_bar"] = figure.scale_bar_mm if figure.scale_bar_mm > 0 else "auto"
        values["scale_bar_corner"] = figure.scale_bar_corner
    if figure.legend:
        values["legend"] = figure.legend_selector.strip() or "*"
        values["legend_corner"] = figure.legend_corner
    if figure.axes:
        values["axes"], values["axes_corner"] = True, figure.axes_corner
    if values and figure.svg:
        values["svg"] = True
    if values and figure.own_color:
        values["overlay_color"] = tuple(float(c) for c in figure.color)
    return values

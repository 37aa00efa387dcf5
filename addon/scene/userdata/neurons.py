"""Neurons as tubes: one curve object per neuron (or per neuron and compartment type), its
polylines bevelled round to the radius of every sample.

A curve (``<neuron>`` or ``<neuron> axon``, a child of the atlas root in the atlas collection,
in atlas mm) has one poly spline per unbranched run of :func:`...plan.userdata.neurons.polylines`,
each point's ``radius`` the sample's in mm under a bevel depth of 1 mm, smooth, capped. A soma
given as one sample is a spline along z whose radii trace a sphere's profile. The object's
``lv_color`` / ``lv_color_srgb`` are what its material (:mod:`.material`) reads; ``lv_neuron``
names the neuron.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ....convert.colors import srgb_to_linear
from ...plan.userdata.neurons import NeuronPart
from ...plan.userdata.palette import unit
from ..objects import link_beside_root
from .material import COLOR_ATTR, COLOR_SRGB_ATTR, user_data_material

__all__ = ["NEURON_PROP", "draw_neurons", "neuron_objects", "remove_neurons"]

NEURON_PROP = "lv_neuron"  # on a neuron's curve object: the neuron's name
#: Round bevel: 2 steps per quarter (a tube of 8 sides, smooth shaded); spheres of 8 rings.
BEVEL_RESOLUTION = 2
SPHERE_RINGS = 8


def neuron_objects(root: Any) -> list[Any]:
    """The atlas's neuron curve objects (linked into a scene), by name."""
    found = [c for c in root.children if NEURON_PROP in c and c.users_scene]
    return sorted(found, key=lambda o: o.name)


def remove_neurons(root: Any) -> None:
    """Remove the atlas's neuron objects and their curves."""
    import bpy

    for obj in [c for c in root.children if NEURON_PROP in c]:
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0:
            bpy.data.curves.remove(data)


def _spline(curve: Any, xyz: np.ndarray, radius: np.ndarray) -> None:
    spline = curve.splines.new("POLY")
    spline.points.add(len(xyz) - 1)
    co = np.ones((len(xyz), 4), np.float32)
    co[:, :3] = xyz
    spline.points.foreach_set("co", co.ravel())
    spline.points.foreach_set("radius", np.ascontiguousarray(radius, np.float32))
    spline.use_smooth = True


def _sphere(curve: Any, centre: np.ndarray, r: float) -> None:
    """A spline along z through ``centre`` whose radii trace a sphere of radius ``r``."""
    angles = np.linspace(0.0, math.pi, SPHERE_RINGS + 1)
    xyz = np.repeat(centre[None, :3], len(angles), axis=0)
    xyz[:, 2] += -r * np.cos(angles)
    _spline(curve, xyz, r * np.sin(angles))


def _curve(part: NeuronPart) -> Any:
    import bpy

    curve = bpy.data.curves.new(part.name, "CURVE")
    curve.dimensions = "3D"
    curve.bevel_mode = "ROUND"
    curve.bevel_depth = 1.0  # mm: each point's radius is the tube's
    curve.bevel_resolution = BEVEL_RESOLUTION
    curve.use_fill_caps = True
    for tube in part.tubes:
        _spline(curve, tube.xyz, tube.radius)
    for x, y, z, r in part.spheres:
        _sphere(curve, np.array([x, y, z]), float(r))
    return curve


def draw_neurons(root: Any, parts: Sequence[NeuronPart]) -> list[Any]:
    """Replace the atlas's neuron objects by one per part of ``parts``; returns them."""
    import bpy

    remove_neurons(root)
    material = user_data_material(root, "neurons")
    made = []
    for part in parts:
        curve = _curve(part)
        curve.materials.append(material)
        obj = bpy.data.objects.new(part.name, curve)
        obj[NEURON_PROP] = part.neuron
        srgb = unit(part.color)
        obj[COLOR_SRGB_ATTR] = srgb
        obj[COLOR_ATTR] = tuple(float(c) for c in srgb_to_linear(np.asarray(srgb)))
        obj.color = (*srgb, 1.0)  # the Solid viewport's object colour
        link_beside_root(root, obj)
        made.append(obj)
    return made

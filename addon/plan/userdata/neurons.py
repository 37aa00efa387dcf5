"""Neurons as tubes: each SWC neuron split into unbranched polylines of one compartment type,
coloured per neuron or per compartment type, and their legend entries.

Every segment from a sample to its parent is a piece of tube of the two samples' radii; a run
of segments with no branch point and one type is one polyline (a curve of the scene). A
segment leaving a soma sample takes its child's radius at both ends (so a dendrite does not
start as a cone of the soma's radius). A soma given as one sample (no soma sample next to it)
and a sample with neither parent nor children are drawn as a sphere of their radius.

Colours: ``neuron`` (the default) gives each neuron the palette's next colour after the point
groups' (:mod:`.palette`); ``type`` gives every compartment type its colour of
:data:`TYPE_COLORS` (others :data:`OTHER_TYPE_COLOR`), the same in every neuron.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .palette import RGB8, LegendEntry, palette8
from .swc import COMPARTMENTS, SOMA, Neuron, read_swc

__all__ = [
    "DEFAULT_NEURON_COLOR",
    "NEURON_COLORINGS",
    "OTHER_TYPE_COLOR",
    "TYPE_COLORS",
    "NeuronPart",
    "Tube",
    "neuron_legend",
    "neuron_parts",
    "polylines",
]

#: ``--neuron-color``: one colour per neuron, or per compartment type.
NEURON_COLORINGS = ("neuron", "type")
DEFAULT_NEURON_COLOR = "neuron"
#: Compartment colours (8-bit sRGB): soma grey, axon red, basal dendrite blue, apical purple.
TYPE_COLORS: dict[int, RGB8] = {
    1: (128, 128, 128), 2: (214, 39, 40), 3: (31, 119, 180), 4: (148, 103, 189),
}  # fmt: skip
#: The colour of every other type (0 undefined, 5 and above custom).
OTHER_TYPE_COLOR: RGB8 = (255, 127, 14)


@dataclass(frozen=True)
class Tube:
    """One unbranched polyline of a neuron: its points (mm) and the tube's radius at each."""

    xyz: np.ndarray  # (k, 3) float64
    radius: np.ndarray  # (k,) float64


@dataclass(frozen=True)
class NeuronPart:
    """What one scene object draws: a neuron (``neuron`` colouring) or one compartment type
    of it (``type``): tubes, spheres ``(m, 4)`` (centre mm, radius mm), colour, names."""

    name: str  # the object's: "cell_1", or "cell_1 axon"
    neuron: str
    label: str  # the legend entry's name: the neuron's, or the compartment's
    kind: str  # "neuron" or "compartment"
    color: RGB8
    tubes: tuple[Tube, ...]
    spheres: np.ndarray


def type_name(t: int) -> str:
    """A compartment type's name: ``soma``, ``axon``, ... or ``type 7``."""
    return COMPARTMENTS.get(int(t), f"type {int(t)}")


def polylines(neuron: Neuron) -> list[np.ndarray]:
    """The neuron's unbranched runs of one type, as sample indices from parent to child
    (each starting at the sample it branches from)."""
    parent, types = neuron.parent, neuron.types
    children: list[list[int]] = [[] for _ in range(len(neuron))]
    for n, p in enumerate(parent.tolist()):
        if p >= 0:
            children[p].append(n)

    def continues(s: int) -> bool:  # the run into s goes on through its only child
        return parent[s] >= 0 and len(children[s]) == 1 and types[children[s][0]] == types[s]

    lines = []
    for s in range(len(neuron)):
        if continues(s):
            continue
        for c in children[s]:
            run = [s, c]
            while continues(run[-1]):
                run.append(children[run[-1]][0])
            lines.append(np.asarray(run, np.int64))
    return lines


def _spheres(neuron: Neuron) -> np.ndarray:
    """Indices of the samples drawn as spheres: one-sample somas and lone samples."""
    parent, types = neuron.parent, neuron.types
    soma_next = np.zeros(len(neuron), bool)  # a soma sample next to this one
    linked = np.zeros(len(neuron), bool)  # any sample next to this one
    child = np.flatnonzero(parent >= 0)
    up = parent[child]
    linked[child] = linked[up] = True
    np.logical_or.at(soma_next, child, types[up] == SOMA)
    np.logical_or.at(soma_next, up, types[child] == SOMA)
    return np.flatnonzero(((types == SOMA) & ~soma_next) | ~linked)


def _tube(neuron: Neuron, run: np.ndarray) -> Tube:
    radius = neuron.radius[run].copy()
    if neuron.types[run[0]] == SOMA and neuron.types[run[1]] != SOMA:
        radius[0] = radius[1]
    return Tube(neuron.xyz[run], radius)


def neuron_parts(
    paths: Sequence[Path], scale: float = 1.0, color_by: str = DEFAULT_NEURON_COLOR,
    first_color: int = 0,
) -> list[NeuronPart]:  # fmt: skip
    """What the SWC files ``paths`` draw (read and checked: InputError, one line): one part
    per neuron, or per neuron and compartment type; neuron colours from the palette's colour
    ``first_color`` on."""
    neurons = [read_swc(Path(p), scale) for p in paths]
    palette = palette8(first_color + len(neurons))[first_color:]
    parts = []
    for neuron, color in zip(neurons, palette, strict=True):
        runs = polylines(neuron)
        spheres = _spheres(neuron)
        if color_by != "type":
            parts.append(_part(neuron, neuron.name, neuron.name, "neuron", color, runs, spheres))
            continue
        kinds = sorted(
            {int(neuron.types[r[1]]) for r in runs} | set(neuron.types[spheres].tolist())
        )
        for t in kinds:
            chosen = [r for r in runs if neuron.types[r[1]] == t]
            balls = spheres[neuron.types[spheres] == t]
            name = type_name(t)
            parts.append(_part(neuron, f"{neuron.name} {name}", name, "compartment",
                               TYPE_COLORS.get(t, OTHER_TYPE_COLOR), chosen, balls))  # fmt: skip
    return parts


def _part(
    neuron: Neuron, name: str, label: str, kind: str, color: RGB8, runs: list[np.ndarray],
    spheres: np.ndarray,
) -> NeuronPart:  # fmt: skip
    balls = np.column_stack([neuron.xyz[spheres], neuron.radius[spheres]]).reshape(-1, 4)
    tubes = tuple(_tube(neuron, r) for r in runs)
    return NeuronPart(name, neuron.name, label, kind, color, tubes, balls)


def neuron_legend(parts: Sequence[NeuronPart]) -> list[LegendEntry]:
    """One entry per neuron (``neuron`` colouring) or per compartment type (``type``), in
    order of first appearance."""
    entries = dict.fromkeys(LegendEntry(p.label, p.color, p.kind) for p in parts)
    return list(entries)

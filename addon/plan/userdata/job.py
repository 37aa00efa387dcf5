"""A render job's own data in the atlas: its point files and neurons checked before anything
renders, what they draw, and the legend entries that name them.

:func:`legend_entries` is the one place a legend finds the names and exact 8-bit sRGB colours
of what a job draws over the atlas, the same the scene draws them in (both come from
:func:`data_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ....convert.errors import ArgumentError
from ..frames import file_identity
from .neurons import DEFAULT_NEURON_COLOR, NEURON_COLORINGS, NeuronPart, neuron_legend, neuron_parts
from .palette import LegendEntry
from .points import PointLayer, point_layer

if TYPE_CHECKING:
    from ..jobs import RenderJob

__all__ = ["DataPlan", "check_user_data", "data_key", "data_plan", "legend_entries"]


@dataclass(frozen=True)
class DataPlan:
    """What a job draws over the atlas: its points (None without point files) and the parts
    of its neurons."""

    points: PointLayer | None
    neurons: list[NeuronPart]

    def legend(self) -> list[LegendEntry]:
        """The point groups' entries, then the neurons' (or compartment types')."""
        points = self.points.legend() if self.points is not None else []
        return points + neuron_legend(self.neurons)


def check_user_data(job: RenderJob, where: str) -> None:
    """Refuse (one line, ArgumentError: exit code 2) a job's bad values for its points and
    neurons, and options that would be ignored; the files themselves are read and checked by
    :func:`data_plan` (InputError, exit code 1)."""
    if not job.neuron_scale > 0:
        raise ArgumentError(f"{where}: --neuron-scale must be > 0, got {job.neuron_scale:g}")
    if job.point_radius is not None and not job.point_radius > 0:
        raise ArgumentError(f"{where}: --point-radius must be > 0 mm, got {job.point_radius:g}")
    if job.neuron_color not in NEURON_COLORINGS:
        raise ArgumentError(
            f"{where}: neuron_color must be one of {', '.join(NEURON_COLORINGS)}, got "
            f"{job.neuron_color!r}"
        )
    if job.point_radius is not None and not job.points:
        raise ArgumentError(f"{where}: --point-radius needs --points FILE (points to size)")
    if not job.neurons and (job.neuron_scale != 1.0 or job.neuron_color != DEFAULT_NEURON_COLOR):
        option = "--neuron-scale" if job.neuron_scale != 1.0 else "--neuron-color"
        raise ArgumentError(f"{where}: {option} needs --neurons FILE.swc (neurons to draw)")


def data_plan(job: RenderJob) -> DataPlan:
    """The points and neuron parts of ``job``: its files read and checked (InputError, one
    line, for a missing or malformed file), each once per process while unchanged."""
    points = point_layer(job.points) if job.points else None
    groups = len(points.groups) if points is not None else 0
    neurons = neuron_parts(job.neurons, job.neuron_scale, job.neuron_color, first_color=groups)
    return DataPlan(points, neurons)


def legend_entries(job: RenderJob) -> list[LegendEntry]:
    """The legend entries of what ``job`` draws over the atlas, in order: each point group
    (name, exact 8-bit sRGB colour: the colour its spheres render in), then each neuron (or,
    with ``neuron_color = "type"``, each compartment type). Empty without points or neurons."""
    return data_plan(job).legend()


def data_key(job: RenderJob) -> str:
    """What the job's own data is drawn from (files' content by size and time, sizes,
    colouring): equal keys draw the same objects."""
    files = [file_identity(p) for p in job.points] + [
        ["swc", file_identity(p)] for p in job.neurons
    ]
    return repr((files, job.point_radius, job.neuron_scale, job.neuron_color))

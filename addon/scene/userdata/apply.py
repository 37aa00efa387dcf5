"""A render job's own data drawn in its atlas's scene: its points and neurons.

:func:`apply_user_data` is called for every image of a batch (the frames of an animation too)
on the atlas the batch reuses, so it rebuilds the objects only where the job's files or
options changed (:func:`...plan.userdata.job.data_key`, kept on the root).
"""

from __future__ import annotations

from typing import Any

from ....convert.progress import Say, say_nothing
from ...plan.jobs import RenderJob
from ...plan.userdata.job import data_key, data_plan
from ...plan.userdata.points import default_point_radius
from ..atlas import Atlas
from .material import follow_volume_look
from .neurons import draw_neurons, neuron_objects, remove_neurons
from .points import draw_points, points_object, remove_points

__all__ = ["DATA_KEY_PROP", "apply_user_data", "follow_volume_look"]

DATA_KEY_PROP = "lv_user_data_key"  # on the atlas root: what its points and neurons show


def _present(root: Any, job: RenderJob) -> bool:
    """Whether the objects the job wants are there (none deleted by hand)."""
    return (points_object(root) is not None) == bool(job.points) and (
        bool(neuron_objects(root)) == bool(job.neurons)
    )


def apply_user_data(atlas: Atlas, job: RenderJob, say: Say = say_nothing) -> None:
    """Draw the job's points and neurons in the atlas (replacing those of an earlier job),
    saying what was drawn; the files were checked with the job (InputError otherwise)."""
    root = atlas.root
    key = data_key(job)
    if root.get(DATA_KEY_PROP) == key and _present(root, job):
        follow_volume_look(root)
        return
    remove_points(root)
    remove_neurons(root)
    plan = data_plan(job)
    if plan.points is not None:
        lo, hi = atlas.bounds_mm()
        radius = job.point_radius or default_point_radius(lo, hi)
        draw_points(root, plan.points, radius)
        groups = len(plan.points.groups)
        names = ", ".join(p.name for p in plan.points.files)
        say(f"points: {len(plan.points):,} spheres in {groups} group{'s' * (groups != 1)} from "
            f"{names} (radius {radius:.3g} mm where not given)")  # fmt: skip
    if plan.neurons:
        draw_neurons(root, plan.neurons)
        n = len(job.neurons)
        say(f"neurons: {n} as tubes from {', '.join(p.name for p in job.neurons)}")
    root[DATA_KEY_PROP] = key
    follow_volume_look(root)

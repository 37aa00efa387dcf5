"""Standard anatomical views: a VTK camera looking at the atlas from one side of the subject.

The sides are named in patient terms and mapped to world axes by the atlas's space (RAS or
LPS); the box is framed like the default camera (:func:`.vtk_camera.framing_distance`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .vtk_camera import DEFAULT_VIEW_ANGLE_DEG, VtkCamera, framing_distance

Vec3 = tuple[float, float, float]

__all__ = [
    "STANDARD_VIEWS",
    "TURNTABLE_AXES",
    "anatomical_direction",
    "standard_view",
    "turntable_axis",
]

#: For each view, (anatomical direction from the centre to the camera, anatomical view up).
#: Anterior/posterior/left/right views keep superior up; superior/inferior views keep anterior
#: up. Directions are named in patient terms and mapped to axes by the atlas' space.
STANDARD_VIEWS: dict[str, tuple[str, str]] = {
    "anterior": ("anterior", "superior"),
    "posterior": ("posterior", "superior"),
    "left": ("left", "superior"),
    "right": ("right", "superior"),
    "superior": ("superior", "anterior"),
    "inferior": ("inferior", "anterior"),
}

_RAS_AXES: dict[str, Vec3] = {
    "right": (1.0, 0.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "anterior": (0.0, 1.0, 0.0),
    "posterior": (0.0, -1.0, 0.0),
    "superior": (0.0, 0.0, 1.0),
    "inferior": (0.0, 0.0, -1.0),
}
#: Each anatomical direction in world coordinates of each space (LPS: x and y of RAS flipped).
_AXES: dict[str, dict[str, Vec3]] = {
    "RAS": _RAS_AXES,
    "LPS": {name: (-x or 0.0, -y or 0.0, z) for name, (x, y, z) in _RAS_AXES.items()},
}


#: The axes a turntable may turn about: the camera's own view up (the default), or an axis of
#: the subject, named by the direction it points to (the turn is counter-clockwise seen from
#: that end, as a positive angle about the axis).
TURNTABLE_AXES: dict[str, str | None] = {
    "view-up": None,
    "superior-inferior": "superior",
    "anterior-posterior": "anterior",
    "left-right": "right",
}


def _space(space: str) -> str:
    sp = space.strip().upper()
    if sp == "UNKNOWN":
        sp = "RAS"
    if sp not in _AXES:
        raise ValueError(f"unknown space {space!r}; expected 'RAS', 'LPS' or 'unknown'")
    return sp


def anatomical_direction(name: str, space: str = "RAS") -> Vec3:
    """The world direction (unit) of anatomical direction ``name`` (``superior``, ``left``...)
    in an atlas of ``space`` (``"RAS"``, ``"LPS"`` or ``"unknown"``, read as RAS)."""
    return _AXES[_space(space)][name]


def turntable_axis(name: str, space: str = "RAS") -> Vec3 | None:
    """The world axis a turntable of axis ``name`` (:data:`TURNTABLE_AXES`) turns about, or
    None for the camera's view up."""
    if name not in TURNTABLE_AXES:
        raise ValueError(f"unknown turntable axis {name!r}; expected one of {list(TURNTABLE_AXES)}")
    direction = TURNTABLE_AXES[name]
    return None if direction is None else anatomical_direction(direction, space)


def standard_view(
    name: str,
    bbox_min_mm: Sequence[float],
    bbox_max_mm: Sequence[float],
    space: str = "RAS",
    *,
    view_angle_deg: float = DEFAULT_VIEW_ANGLE_DEG,
    margin: float = 1.1,
    aspect: float = 1.0,
) -> VtkCamera:
    """A VTK camera looking at the atlas box from one anatomical side.

    ``name`` is one of ``anterior``, ``posterior``, ``left``, ``right``, ``superior``,
    ``inferior``: the side of the subject the camera sits on (an "anterior" view faces the
    subject's front, so the subject's left appears on the image's right). Side views keep
    superior up; superior and inferior views keep anterior up.

    ``space`` names the atlas' axes: ``"RAS"`` (+x right, +y anterior, +z superior), ``"LPS"``
    (+x left, +y posterior, +z superior) or ``"unknown"``, which is treated as RAS: the views
    are then only correct if the data really is RAS, so label them as a guess. The box's
    projected corners span ``1 / margin`` of image ``aspect`` (w / h) along its tighter side.
    """
    key = name.strip().lower()
    if key not in STANDARD_VIEWS:
        raise ValueError(f"unknown view {name!r}; expected one of {sorted(STANDARD_VIEWS)}")
    towards, up_name = STANDARD_VIEWS[key]
    axes = _AXES[_space(space)]
    lo = np.asarray(bbox_min_mm, dtype=np.float64)
    hi = np.asarray(bbox_max_mm, dtype=np.float64)
    centre = (lo + hi) / 2.0
    d = np.asarray(axes[towards], dtype=np.float64)
    dist = framing_distance(lo, hi, d, axes[up_name], view_angle_deg, aspect, margin)
    position = centre + dist * d
    return VtkCamera(
        position=tuple(position),
        focal_point=tuple(centre),
        view_up=axes[up_name],
        view_angle_deg=view_angle_deg,
    )

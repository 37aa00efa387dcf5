"""VTK's camera model as arithmetic, no bpy: cameras, their checks, projection, framing, orbits.

VTK's camera model (vtkCamera / vtkPerspectiveTransform::SetupCamera):

* view plane normal ``n = normalize(position - focal_point)``;
* ``sideways = normalize(view_up x n)`` and the orthogonalised view up ``up = n x sideways``
  (what ``vtkCamera::OrthogonalizeViewUp`` stores);
* the view angle is the *vertical* field of view (``UseHorizontalViewAngle`` is off by
  default), whatever the image's aspect ratio; the horizontal extent is scaled by
  ``aspect = width / height``.

Camera parameters are atlas millimetres, like VTK's. :mod:`..scene.camera` places a Blender
camera from them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_VIEW_ANGLE_DEG",
    "SEED_CAMERA",
    "VtkCamera",
    "camera_basis",
    "camera_problem",
    "frame_points",
    "framing_distance",
    "orbit_camera",
    "project_vtk",
    "vtk_view_basis",
]

Vec3 = tuple[float, float, float]


#: VTK's default vertical view angle (degrees), the seed's too.
DEFAULT_VIEW_ANGLE_DEG = 30.0


@dataclass(frozen=True)
class VtkCamera:
    """A VTK-style camera in atlas millimetres.

    ``view_angle_deg`` is the vertical field of view in degrees (VTK's ``SetViewAngle``);
    ``parallel_scale`` None is a perspective camera, a number an orthographic one showing
    that many mm from the image's centre to its top edge (VTK's ``ParallelProjection`` on, with
    ``SetParallelScale``).
    """

    position: Vec3
    focal_point: Vec3
    view_up: Vec3
    view_angle_deg: float = DEFAULT_VIEW_ANGLE_DEG
    parallel_scale: float | None = None

    @property
    def distance(self) -> float:
        """From the position to the focal point (mm)."""
        return float(np.linalg.norm(np.subtract(self.position, self.focal_point)))

    def mm_per_pixel(self, height: int) -> float:
        """Millimetres one pixel spans at the focal point's depth in an image ``height``
        pixels high: exact for an orthographic camera, at the focal plane for a perspective
        one (VTK's model: the vertical view angle spans the height)."""
        if self.parallel_scale is not None:
            return 2.0 * self.parallel_scale / height
        return 2.0 * self.distance * math.tan(math.radians(self.view_angle_deg) / 2.0) / height

    def orthographic(self, parallel_scale: float | None = None) -> VtkCamera:
        """This camera made orthographic: ``parallel_scale`` mm (default: what the
        perspective view shows at its focal plane, so the framing stays)."""
        if parallel_scale is None:
            half = math.tan(math.radians(self.view_angle_deg) / 2.0)
            parallel_scale = self.parallel_scale or self.distance * half
        return replace(self, parallel_scale=float(parallel_scale))

    def __post_init__(self) -> None:
        for field in ("position", "focal_point", "view_up"):
            value = tuple(float(v) for v in getattr(self, field))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"VtkCamera.{field} must be 3 finite numbers, got {value!r}")
            object.__setattr__(self, field, value)
        angle = float(self.view_angle_deg)
        if not 0.0 < angle < 180.0:
            raise ValueError(f"VtkCamera.view_angle_deg must be in (0, 180), got {angle}")
        object.__setattr__(self, "view_angle_deg", angle)
        if self.parallel_scale is not None:
            scale = float(self.parallel_scale)
            if not (math.isfinite(scale) and scale > 0.0):
                raise ValueError(f"VtkCamera.parallel_scale must be > 0 mm, got {scale}")
            object.__setattr__(self, "parallel_scale", scale)
        vtk_view_basis(self)  # raises on a degenerate camera


def vtk_view_basis(cam: VtkCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sideways, up, normal)``: the orthonormal rows of VTK's view rotation.

    ``normal`` points from the focal point towards the camera; ``up`` is the view up
    orthogonalised against the view direction, as ``vtkCamera::OrthogonalizeViewUp`` does.
    Raises ValueError when position and focal point coincide or view up is parallel to the
    view direction.
    """
    return camera_basis(
        np.asarray(cam.position), np.asarray(cam.focal_point), np.asarray(cam.view_up)
    )


def camera_problem(position: Any, focal_point: Any, view_up: Any) -> str | None:
    """Why a camera with these parameters cannot be placed, or None when it can.

    The one definition of a degenerate VTK camera: position and focal point coincide (no view
    direction), or the view up is zero or parallel to the view direction (no "up" on screen).
    """
    normal = np.asarray(position, dtype=np.float64) - np.asarray(focal_point, dtype=np.float64)
    if not np.linalg.norm(normal) > 0.0:
        return (
            f"the camera position {_fmt(position)} is the focal point: "
            "the camera has no direction to look in"
        )
    up = np.asarray(view_up, dtype=np.float64)
    sideways = np.cross(up, normal / np.linalg.norm(normal))
    if not np.linalg.norm(sideways) > 1e-12 * max(1.0, float(np.linalg.norm(up))):
        if not np.linalg.norm(up) > 0.0:
            return "the camera view up is zero: it must point up on the screen"
        return (
            f"the camera view up {_fmt(view_up)} is parallel to the view direction "
            f"{_fmt(-normal / np.linalg.norm(normal))}: choose a view up across it"
        )
    return None


def _fmt(v: Any) -> str:
    return "(" + ", ".join(f"{float(x) + 0.0:g}" for x in v) + ")"  # + 0.0: no "-0"


def camera_basis(
    position: np.ndarray, focal: np.ndarray, view_up: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sideways, up, normal)`` of a camera at ``position`` looking at ``focal`` (any units);
    ValueError where :func:`camera_problem` finds it degenerate."""
    problem = camera_problem(position, focal, view_up)
    if problem is not None:
        raise ValueError(problem)
    normal = np.asarray(position, dtype=np.float64) - np.asarray(focal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    sideways = np.cross(np.asarray(view_up, dtype=np.float64), normal)
    sideways = sideways / np.linalg.norm(sideways)
    up = np.cross(normal, sideways)
    return sideways, up, normal


#: The seed notebook's camera (createDummyRenderer): position, focal point, view up, 30 degrees.
SEED_CAMERA = VtkCamera(
    position=(-256.0, -256.0, 512.0),
    focal_point=(0.0, 0.0, 255.0),
    view_up=(0.46, -0.80, -0.38),
    view_angle_deg=DEFAULT_VIEW_ANGLE_DEG,
)


def project_vtk(points_mm: Any, cam: VtkCamera, width: int, height: int) -> np.ndarray:
    """Pixel coordinates ``(N, 2)`` where VTK's camera ``cam`` shows ``points_mm`` ``(N, 3)``.

    Image of ``width`` x ``height`` pixels; x grows to the right, y *down* from the top-left
    corner, and pixel ``(i, j)`` covers ``[i, i+1) x [j, j+1)`` (its centre is at +0.5). This is
    VTK's own model (view transform, perspective with the vertical view angle, or the
    parallel scale of an orthographic camera, and ``aspect = width / height``, no window
    centre or shear) written with numpy; points at or behind the camera plane come back as
    NaN.
    """
    pts = np.asarray(points_mm, dtype=np.float64)
    single = pts.ndim == 1
    pts = np.atleast_2d(pts)
    if pts.shape[-1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width} x {height}")
    sideways, up, normal = vtk_view_basis(cam)
    rel = pts - np.asarray(cam.position)
    xv = rel @ sideways
    yv = rel @ up
    depth = -(rel @ normal)  # distance in front of the camera
    aspect = width / height
    if cam.parallel_scale is not None:  # orthographic: the same scale at every depth
        half = np.full_like(depth, cam.parallel_scale)
    else:
        half = depth * math.tan(math.radians(cam.view_angle_deg) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_x = xv / (half * aspect)
        ndc_y = yv / half
    px = (ndc_x + 1.0) * 0.5 * width
    py = (1.0 - ndc_y) * 0.5 * height
    out = np.stack([px, py], axis=-1)
    out[~(depth > 0.0)] = np.nan
    return out[0] if single else out


def _view_frame(
    towards_camera: Any, view_up: Sequence[float], view_angle_deg: float, aspect: float,
    margin: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:  # fmt: skip
    """The camera's unit axes (towards the camera, right, up) and the tangents of the half
    view angles (horizontal, vertical) shrunk by ``margin``: what both framings share."""
    d = np.asarray(towards_camera, dtype=np.float64)
    d = d / np.linalg.norm(d)
    right = np.cross(-d, np.asarray(view_up, dtype=np.float64))
    if not np.linalg.norm(right) > 1e-9:
        raise ValueError("camera view up is zero or parallel to the view direction")
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)
    tan_v = math.tan(math.radians(view_angle_deg) / 2.0) / margin
    return d, right, up, tan_v * aspect, tan_v


def framing_distance(
    lo: np.ndarray,
    hi: np.ndarray,
    towards_camera: np.ndarray,
    view_up: Sequence[float],
    view_angle_deg: float,
    aspect: float,
    margin: float,
) -> float:
    """The distance from the box centre at which all 8 corners of the box ``[lo, hi]`` project
    inside the image, their extent ``margin`` times smaller than the image's: the box fills
    the frame along its tighter side (a bounding sphere would leave it small in the frame)."""
    d, right, up, tan_h, tan_v = _view_frame(towards_camera, view_up, view_angle_deg, aspect,
                                             margin)  # fmt: skip
    centre = (lo + hi) / 2.0
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in
                        (lo[2], hi[2])]) - centre  # fmt: skip
    toward = corners @ d  # how far each corner sits towards the camera
    need_h = toward + np.abs(corners @ right) / tan_h
    need_v = toward + np.abs(corners @ up) / tan_v
    radius = max(float(np.linalg.norm(hi - lo) / 2.0), 1e-6)
    return max(float(need_h.max()), float(need_v.max()), 1.05 * radius)


def orbit_camera(cam: VtkCamera, degrees: float, axis: Sequence[float] | None = None) -> VtkCamera:
    """``cam`` turned by ``degrees`` about ``axis`` (world, default its view up) through the
    focal point: its position and its view up turn together, so about another axis than the
    view up the picture also turns within the frame (from above, about the vertical, it
    spins in place)."""
    f = np.asarray(cam.focal_point, float)
    k = np.asarray(cam.view_up if axis is None else axis, float)
    k = k / np.linalg.norm(k)
    a = np.radians(degrees)

    def turn(v: np.ndarray) -> np.ndarray:  # Rodrigues' rotation of v about k
        return v * np.cos(a) + np.cross(k, v) * np.sin(a) + k * np.dot(k, v) * (1 - np.cos(a))

    position = f + turn(np.asarray(cam.position, float) - f)
    up = cam.view_up if axis is None else tuple(turn(np.asarray(cam.view_up, float)).tolist())
    return replace(cam, position=tuple(position.tolist()), view_up=up)


def frame_points(
    points: Any,
    towards_camera: Sequence[float],
    view_up: Sequence[float],
    view_angle_deg: float,
    aspect: float,
    margin: float,
) -> VtkCamera:
    """A camera looking along ``-towards_camera`` that frames ``points`` (N, 3), centred.

    The focal point moves across the view until the points' projected extent is centred in
    the image, and the distance is the least at which every point projects inside the image
    with its extent ``margin`` times smaller than the image's along the tighter side (as
    :func:`framing_distance` does for a box): what is seen fills the frame, whatever part of
    the atlas it is.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d, right, up, tan_h, tan_v = _view_frame(towards_camera, view_up, view_angle_deg, aspect,
                                             margin)  # fmt: skip
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    radius = max(float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)) / 2.0), 1e-6)
    # the points along the view axes, once: each round only moves the centre (no N x 3 copy)
    along_d, along_r, along_u = pts @ d, pts @ right, pts @ up
    for _ in range(6):  # perspective: centring and distance settle in a few rounds
        toward = along_d - centre @ d
        rel_r, rel_u = along_r - centre @ right, along_u - centre @ up
        dist = max(
            float((toward + np.abs(rel_r) / tan_h).max()),
            float((toward + np.abs(rel_u) / tan_v).max()),
            1.05 * radius,
        )
        depth = dist - toward  # in front of the camera at centre + dist * d
        x = rel_r / depth  # tangent of the angle off the view axis
        y = rel_u / depth
        shift_x = (x.max() + x.min()) / 2.0 * dist
        shift_y = (y.max() + y.min()) / 2.0 * dist
        centre = centre + shift_x * right + shift_y * up
    return VtkCamera(tuple(centre + dist * d), tuple(centre), tuple(view_up), view_angle_deg)

"""Cameras placed exactly as VTK's ``vtkCamera`` would place them.

Camera parameters are given in atlas millimetres, like VTK's (position, focal point, view up,
vertical view angle). The atlas root empty's ``matrix_world`` (``atlas_to_world``) maps atlas mm
to Blender metres; the camera object is placed in world space so that it sees the atlas exactly
as VTK would see the same data in millimetres.

VTK's camera model (vtkCamera / vtkPerspectiveTransform::SetupCamera):

* view plane normal ``n = normalize(position - focal_point)``;
* ``sideways = normalize(view_up x n)`` and the orthogonalised view up ``up = n x sideways``
  (what ``vtkCamera::OrthogonalizeViewUp`` stores);
* the view angle is the *vertical* field of view (``UseHorizontalViewAngle`` is off by
  default), whatever the image's aspect ratio; the horizontal extent is scaled by
  ``aspect = width / height``.

A Blender camera looks down its local -Z axis with local +Y up, so its rotation columns are
``(sideways, up, n)``; ``sensor_fit = 'VERTICAL'`` with ``angle_y`` = view angle keeps the
vertical field of view fixed for landscape and portrait images alike, as VTK does.

Only ``bpy.data`` and the objects passed in are used (no ``bpy.ops``, no ``bpy.context``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    from mathutils import Matrix

__all__ = [
    "SEED_CAMERA",
    "VtkCamera",
    "camera_problem",
    "frame_bounds_camera",
    "framing_distance",
    "project_vtk",
    "set_vtk_camera",
    "vtk_view_basis",
]

Vec3 = tuple[float, float, float]


#: VTK's default vertical view angle (degrees), the seed's too.
DEFAULT_VIEW_ANGLE_DEG = 30.0


@dataclass(frozen=True)
class VtkCamera:
    """A VTK-style perspective camera in atlas millimetres.

    ``view_angle_deg`` is the vertical field of view in degrees (VTK's ``SetViewAngle``).
    """

    position: Vec3
    focal_point: Vec3
    view_up: Vec3
    view_angle_deg: float = DEFAULT_VIEW_ANGLE_DEG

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
        vtk_view_basis(self)  # raises on a degenerate camera


def vtk_view_basis(cam: VtkCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sideways, up, normal)``: the orthonormal rows of VTK's view rotation.

    ``normal`` points from the focal point towards the camera; ``up`` is the view up
    orthogonalised against the view direction, as ``vtkCamera::OrthogonalizeViewUp`` does.
    Raises ValueError when position and focal point coincide or view up is parallel to the
    view direction.
    """
    return _basis(np.asarray(cam.position), np.asarray(cam.focal_point), np.asarray(cam.view_up))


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


def _basis(
    position: np.ndarray, focal: np.ndarray, view_up: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    VTK's own model (view transform, perspective with the vertical view angle and
    ``aspect = width / height``, no window centre or shear) written with numpy; points at or
    behind the camera plane come back as NaN.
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
    tan_half = math.tan(math.radians(cam.view_angle_deg) / 2.0)
    aspect = width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_x = xv / (depth * tan_half * aspect)
        ndc_y = yv / (depth * tan_half)
    px = (ndc_x + 1.0) * 0.5 * width
    py = (1.0 - ndc_y) * 0.5 * height
    out = np.stack([px, py], axis=-1)
    out[~(depth > 0.0)] = np.nan
    return out[0] if single else out


# --- Blender side -------------------------------------------------------------------------


def _to_world(atlas_to_world: Matrix, p: Sequence[float]) -> np.ndarray:
    m = np.array(atlas_to_world, dtype=np.float64)
    return m[:3, :3] @ np.asarray(p, dtype=np.float64) + m[:3, 3]


def _dir_to_world(atlas_to_world: Matrix, v: Sequence[float]) -> np.ndarray:
    m = np.array(atlas_to_world, dtype=np.float64)
    return m[:3, :3] @ np.asarray(v, dtype=np.float64)


def _uniform_scale(atlas_to_world: Matrix) -> float:
    """The mean axis scale of the linear part (mm -> m: 0.001 for the standard root)."""
    m = np.array(atlas_to_world, dtype=np.float64)[:3, :3]
    return float(np.mean(np.linalg.norm(m, axis=0)))


def _scene_sphere(scene: Any, exclude: Iterable[Any] = ()) -> tuple[np.ndarray, float] | None:
    """Bounding sphere (centre, radius) in world units of the scene's renderable objects."""
    excluded = {id(o) for o in exclude}
    corners = []
    for obj in scene.objects:
        if id(obj) in excluded or obj.type in {"CAMERA", "LIGHT", "EMPTY", "SPEAKER"}:
            continue
        mw = np.array(obj.matrix_world, dtype=np.float64)
        box = np.array([tuple(c) for c in obj.bound_box], dtype=np.float64)
        if box.size == 0:
            continue
        corners.append(box @ mw[:3, :3].T + mw[:3, 3])
    if not corners:
        return None
    allc = np.concatenate(corners)
    lo, hi = allc.min(axis=0), allc.max(axis=0)
    return (lo + hi) / 2.0, float(np.linalg.norm(hi - lo) / 2.0)


def _clip_range(cam_pos: np.ndarray, centre: np.ndarray, radius: float) -> tuple[float, float]:
    """clip_start / clip_end that keep a sphere whole, with a comfortable margin."""
    radius = max(float(radius), 1e-6)
    dist = float(np.linalg.norm(np.asarray(centre) - cam_pos))
    clip_end = (dist + radius) * 1.5
    near = dist - radius * 1.5
    # Cycles has no depth buffer: a small clip_start costs nothing, so err on the small side.
    clip_start = near * 0.5 if near > 0.0 else radius * 1e-4
    clip_start = max(clip_start, clip_end * 1e-7)
    return clip_start, clip_end


def set_vtk_camera(
    scene: Any,
    cam: VtkCamera,
    atlas_to_world: Matrix,
    name: str = "Label Volumes Camera",
    *,
    scene_radius_m: float | None = None,
    scene_center_m: Sequence[float] | None = None,
    bounds_mm: tuple[Sequence[float], Sequence[float]] | None = None,
) -> Any:
    """Create or reuse the camera object ``name``, place it as VTK would, make it scene.camera.

    ``atlas_to_world`` is the atlas root's ``matrix_world`` (atlas mm -> Blender metres); it
    should be a similarity (rotation, uniform scale, translation). A mirroring root
    (negative determinant) mirrors the image relative to VTK's, which no camera can undo.

    Clipping: the camera's clip range covers a sphere given by ``scene_center_m`` /
    ``scene_radius_m`` (world units; the centre defaults to the focal point), or by
    ``bounds_mm`` (atlas mm bounding box), or else by the bounding boxes of the scene's objects;
    with none of those, by ten times the focal distance around the camera.

    The camera object is linked to the scene's master collection if not already in the scene
    and is unparented (its matrix_world is set directly).
    """
    import bpy
    from mathutils import Matrix

    pos_w = _to_world(atlas_to_world, cam.position)
    foc_w = _to_world(atlas_to_world, cam.focal_point)
    up_w = _dir_to_world(atlas_to_world, cam.view_up)
    sideways, up, normal = _basis(pos_w, foc_w, up_w)

    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type != "CAMERA":
        raise ValueError(f"object {name!r} exists and is not a camera ({obj.type})")
    if obj is None:
        data = bpy.data.cameras.new(name)
        obj = bpy.data.objects.new(name, data)
    if obj.name not in scene.objects:
        scene.collection.objects.link(obj)
    obj.parent = None
    data = obj.data
    data.type = "PERSP"
    data.sensor_fit = "VERTICAL"
    data.angle_y = math.radians(cam.view_angle_deg)
    data.shift_x = 0.0
    data.shift_y = 0.0

    rot = np.stack([sideways, up, normal], axis=1)
    mat = np.eye(4)
    mat[:3, :3] = rot
    mat[:3, 3] = pos_w
    obj.matrix_world = Matrix(mat.tolist())

    # Clip range.
    sphere: tuple[np.ndarray, float] | None = None
    if scene_radius_m is not None:
        centre = foc_w if scene_center_m is None else np.asarray(scene_center_m, dtype=float)
        sphere = (centre, float(scene_radius_m))
    elif bounds_mm is not None:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds_mm)
        sphere = (
            _to_world(atlas_to_world, (lo + hi) / 2.0),
            float(np.linalg.norm(hi - lo) / 2.0) * _uniform_scale(atlas_to_world),
        )
    else:
        sphere = _scene_sphere(scene, exclude=(obj,))
    if sphere is None:
        dist = float(np.linalg.norm(foc_w - pos_w))
        data.clip_start, data.clip_end = dist * 1e-3, dist * 10.0
    else:
        data.clip_start, data.clip_end = _clip_range(pos_w, sphere[0], sphere[1])
    scene.camera = obj
    return obj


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
    d = towards_camera / np.linalg.norm(towards_camera)
    up = np.asarray(view_up, dtype=np.float64)
    right = np.cross(-d, up)
    if not np.linalg.norm(right) > 1e-9:
        raise ValueError("camera view up is zero or parallel to the view direction")
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)
    tan_v = math.tan(math.radians(view_angle_deg) / 2.0) / margin
    tan_h = tan_v * aspect
    centre = (lo + hi) / 2.0
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in
                        (lo[2], hi[2])]) - centre  # fmt: skip
    toward = corners @ d  # how far each corner sits towards the camera
    need_h = toward + np.abs(corners @ right) / tan_h
    need_v = toward + np.abs(corners @ up) / tan_v
    radius = max(float(np.linalg.norm(hi - lo) / 2.0), 1e-6)
    return max(float(need_h.max()), float(need_v.max()), 1.05 * radius)


def _scene_aspect(scene: Any) -> float:
    r = scene.render
    return (r.resolution_x * r.pixel_aspect_x) / (r.resolution_y * r.pixel_aspect_y)


def frame_bounds_camera(
    scene: Any,
    bbox_min_mm: Sequence[float],
    bbox_max_mm: Sequence[float],
    atlas_to_world: Matrix,
    direction: Sequence[float] = (-256.0, -256.0, 257.0),
    view_up: Sequence[float] = (0.46, -0.80, -0.38),
    view_angle_deg: float = DEFAULT_VIEW_ANGLE_DEG,
    margin: float = 1.1,
    name: str = "Label Volumes Camera",
) -> Any:
    """A default camera framing the atlas box ``[bbox_min_mm, bbox_max_mm]`` whole.

    ``direction`` points from the box centre towards the camera (atlas mm, any length); the
    default is the seed notebook's oblique view (its camera position minus its focal point)
    with its view up, so default renders compare directly with the seed's figures. The
    bounding sphere of the box, times ``margin``, fits the vertical field of view and, for a
    portrait image, the horizontal one (from the scene's resolution): the projected box
    corners span ``1 / margin`` of the image along its tighter side. Returns the camera
    object (also made ``scene.camera``).
    """
    lo = np.asarray(bbox_min_mm, dtype=np.float64)
    hi = np.asarray(bbox_max_mm, dtype=np.float64)
    centre = (lo + hi) / 2.0
    d = np.asarray(direction, dtype=np.float64)
    if not np.linalg.norm(d) > 0:
        raise ValueError("direction must be non-zero")
    d = d / np.linalg.norm(d)
    dist = framing_distance(lo, hi, d, view_up, view_angle_deg, _scene_aspect(scene), margin)
    cam = VtkCamera(
        position=tuple(centre + dist * d),
        focal_point=tuple(centre),
        view_up=tuple(view_up),
        view_angle_deg=view_angle_deg,
    )
    return set_vtk_camera(scene, cam, atlas_to_world, name, bounds_mm=(lo, hi))

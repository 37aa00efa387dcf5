"""Blender cameras placed exactly as VTK's ``vtkCamera`` would place them.

Camera parameters are given in atlas millimetres, like VTK's (position, focal point, view up,
vertical view angle). The atlas root empty's ``matrix_world`` (``atlas_to_world``) maps atlas mm
to Blender metres; the camera object is placed in world space so that it sees the atlas exactly
as VTK would see the same data in millimetres.

VTK's camera model is :mod:`..plan.vtk_camera`. A Blender camera looks down its local -Z
axis with local +Y up, so its rotation columns are ``(sideways, up, n)``; ``sensor_fit =
'VERTICAL'`` with ``angle_y`` = view angle keeps the vertical field of view fixed for landscape
and portrait images alike, as VTK does.

Only ``bpy.data`` and the objects passed in are used (no ``bpy.ops``, no ``bpy.context``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..plan.vtk_camera import DEFAULT_VIEW_ANGLE_DEG, VtkCamera, camera_basis, framing_distance

if TYPE_CHECKING:  # pragma: no cover - typing only
    from mathutils import Matrix

    from .atlas import Atlas

__all__ = ["camera_as_vtk", "frame_bounds_camera", "set_vtk_camera"]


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
    sideways, up, normal = camera_basis(pos_w, foc_w, up_w)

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
    data.sensor_fit = "VERTICAL"
    data.angle_y = math.radians(cam.view_angle_deg)
    if cam.parallel_scale is None:
        data.type = "PERSP"
    else:  # the vertical extent (sensor fit) is twice VTK's parallel scale
        data.type = "ORTHO"
        data.ortho_scale = 2.0 * cam.parallel_scale * _uniform_scale(atlas_to_world)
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


def camera_as_vtk(scene: Any, atlas: Atlas) -> VtkCamera:
    """The scene camera expressed as VTK parameters in atlas mm."""
    cam = scene.camera
    to_atlas = atlas.atlas_to_world.inverted()
    m = to_atlas @ cam.matrix_world
    position = m.translation
    from mathutils import Vector

    forward = (m.to_3x3() @ Vector((0, 0, -1))).normalized()
    up = (m.to_3x3() @ Vector((0, 1, 0))).normalized()
    lo, hi = atlas.bounds_mm()
    centre = np.add(lo, hi) / 2
    distance = float(np.dot(np.subtract(centre, position), forward))
    focal = np.asarray(position) + distance * np.asarray(forward)
    angle = float(np.degrees(cam.data.angle_y))
    parallel = None
    if cam.data.type == "ORTHO":
        parallel = cam.data.ortho_scale / 2.0 / _uniform_scale(atlas.atlas_to_world)
    return VtkCamera(tuple(position), tuple(focal.tolist()), tuple(up), angle, parallel)

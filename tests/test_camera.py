"""The VTK-style camera: numpy model vs the real vtkCamera, and Blender renders vs VTK."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from label_volumes.addon.plan.views import standard_view
from label_volumes.addon.plan.vtk_camera import (
    SEED_CAMERA,
    VtkCamera,
    camera_problem,
    project_vtk,
    vtk_view_basis,
)
from label_volumes.addon.scene.camera import frame_bounds_camera, set_vtk_camera

vtk = pytest.importorskip("vtk")


def _vtk_camera(cam: VtkCamera):
    c = vtk.vtkCamera()
    c.SetPosition(*cam.position)
    c.SetFocalPoint(*cam.focal_point)
    c.SetViewUp(*cam.view_up)
    c.SetViewAngle(cam.view_angle_deg)
    return c


def _vtk_project(cam: VtkCamera, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (x right, y down) from the real vtkCamera's projection matrix."""
    m4 = _vtk_camera(cam).GetCompositeProjectionTransformMatrix(width / height, -1, 1)
    m = np.array([[m4.GetElement(i, j) for j in range(4)] for i in range(4)])
    h = np.c_[points, np.ones(len(points))] @ m.T
    ndc = h[:, :3] / h[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height]


# A camera with an awkward, non-orthogonal view up and the blob's position (atlas mm).
CAM = VtkCamera(
    position=(-70.0, -45.0, 60.0),
    focal_point=(2.0, 1.0, -3.0),
    view_up=(0.5, -0.3, 0.9),
    view_angle_deg=30.0,
)
BLOB_MM = (10.0, -7.0, 9.0)


# --- numpy model vs VTK (no Blender) ---------------------------------------------------------


@pytest.mark.parametrize("size", [(96, 96), (120, 80), (64, 100)])
@pytest.mark.parametrize("cam", [CAM, SEED_CAMERA], ids=["awkward", "seed"])
def test_project_vtk_matches_vtk(cam: VtkCamera, size: tuple[int, int]) -> None:
    rng = np.random.default_rng(7)
    pts = np.asarray(cam.focal_point) + rng.uniform(-60, 60, size=(200, 3))
    got = project_vtk(pts, cam, *size)
    want = _vtk_project(cam, pts, *size)
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)


def test_project_vtk_matches_world_to_display() -> None:
    """Pixel-centre convention: VTK's own WorldToDisplay, flipped to y-down, agrees."""
    ren = vtk.vtkRenderer()
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(120, 80)
    c = ren.GetActiveCamera()
    c.SetPosition(*CAM.position)
    c.SetFocalPoint(*CAM.focal_point)
    c.SetViewUp(*CAM.view_up)
    c.SetViewAngle(CAM.view_angle_deg)
    for p in [(0.0, 0.0, 0.0), BLOB_MM, (-12.0, 20.0, 3.0)]:
        ren.SetWorldPoint(*p, 1.0)
        ren.WorldToDisplay()
        dx, dy, _ = ren.GetDisplayPoint()
        np.testing.assert_allclose(project_vtk(p, CAM, 120, 80), (dx, 80 - dy), atol=1e-6)


def test_view_up_is_orthogonalised_like_vtk() -> None:
    c = _vtk_camera(CAM)
    c.OrthogonalizeViewUp()
    _, up, normal = vtk_view_basis(CAM)
    np.testing.assert_allclose(up, c.GetViewUp(), atol=1e-12)
    np.testing.assert_allclose(-normal, c.GetDirectionOfProjection(), atol=1e-12)


def test_points_behind_the_camera_are_nan() -> None:
    behind = 2 * np.asarray(CAM.position) - np.asarray(CAM.focal_point)
    assert np.isnan(project_vtk([behind], CAM, 10, 10)).all()


def test_degenerate_cameras_are_refused() -> None:
    with pytest.raises(ValueError, match=r"position \(0, 0, 1\) is the focal point"):
        VtkCamera((0, 0, 1), (0, 0, 1), (0, 1, 0))
    with pytest.raises(ValueError, match=r"view up \(0, 0, 5\) is parallel to the view dir"):
        VtkCamera((0, 0, 1), (0, 0, 0), (0, 0, 5))
    with pytest.raises(ValueError, match="view up is zero"):
        VtkCamera((0, 0, 1), (0, 0, 0), (0, 0, 0))
    assert camera_problem((0, 0, 1), (0, 0, 0), (0, 1, 0)) is None


# --- standard views ------------------------------------------------------------------------

BOX = ((-80.0, -60.0, 180.0), (100.0, 90.0, 320.0))


def _corners(box) -> np.ndarray:
    lo, hi = box
    return np.array(
        [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


# Patient directions as unit vectors in each space.
DIRS = {
    "RAS": {"right": (1, 0, 0), "anterior": (0, 1, 0), "superior": (0, 0, 1)},
    "LPS": {"right": (-1, 0, 0), "anterior": (0, -1, 0), "superior": (0, 0, 1)},
}


@pytest.mark.parametrize("space", ["RAS", "LPS", "unknown"])
def test_standard_views_point_the_right_way(space: str) -> None:
    d = DIRS["RAS" if space == "unknown" else space]
    right, ant, sup = (np.asarray(d[k], dtype=float) for k in ("right", "anterior", "superior"))
    centre = (np.asarray(BOX[0]) + np.asarray(BOX[1])) / 2
    # view name -> (where the camera sits, what is up in the image, what is image-right)
    expect = {
        "anterior": (ant, sup, -right),  # facing the subject: their left on our right
        "posterior": (-ant, sup, right),
        "left": (-right, sup, -ant),  # from their left: nose to the image left
        "right": (right, sup, ant),
        "superior": (sup, ant, right),  # from above, nose up: their right on our right
        "inferior": (-sup, ant, -right),
    }
    for name, (towards, up, img_right) in expect.items():
        cam = standard_view(name, *BOX, space)
        offset = np.asarray(cam.position) - centre
        assert np.allclose(offset / np.linalg.norm(offset), towards), name
        assert np.allclose(cam.focal_point, centre)
        c0 = project_vtk(centre, cam, 100, 100)
        above = project_vtk(centre + 10 * up, cam, 100, 100)
        to_right = project_vtk(centre + 10 * img_right, cam, 100, 100)
        assert above[1] < c0[1] - 1 and abs(above[0] - c0[0]) < 1e-6, name
        assert to_right[0] > c0[0] + 1 and abs(to_right[1] - c0[1]) < 1e-6, name
        # The whole box is in view.
        px = project_vtk(_corners(BOX), cam, 100, 100)
        assert (px >= 0).all() and (px <= 100).all(), name


def test_standard_view_rejects_bad_names() -> None:
    with pytest.raises(ValueError, match=r"^unknown view 'frontal'; expected one of \['anterior'"):
        standard_view("frontal", *BOX, "RAS")
    with pytest.raises(ValueError, match=r"^unknown space 'RAI'; expected 'RAS', 'LPS' or 'unk"):
        standard_view("anterior", *BOX, "RAI")


# --- Blender ---------------------------------------------------------------------------------


def _sized_scene(bpy, size: tuple[int, int]):
    """The first scene rendering ``size`` pixels, and :func:`_root_matrix`."""
    scene = bpy.data.scenes[0]
    scene.render.resolution_x, scene.render.resolution_y = size
    return scene, _root_matrix()


def _root_matrix():
    from mathutils import Matrix

    # Atlas mm -> metres, then moved and turned as a user might.
    return (
        Matrix.Translation((0.3, -0.2, 0.15))
        @ Matrix.Rotation(math.radians(35), 4, "Z")
        @ Matrix.Rotation(math.radians(-20), 4, "X")
        @ Matrix.Scale(0.001, 4)
    )


def _blender_project(bpy, scene, cam_obj, points_mm, atlas_to_world) -> np.ndarray:
    """Pixel coordinates (y down) of atlas points as Blender's camera frames them."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    w, h = scene.render.resolution_x, scene.render.resolution_y
    out = []
    for p in points_mm:
        ndc = world_to_camera_view(scene, cam_obj, atlas_to_world @ Vector(p))
        out.append((ndc.x * w, (1 - ndc.y) * h, ndc.z))
    return np.array(out)


@pytest.mark.parametrize("size", [(96, 96), (120, 80), (64, 100)])
def test_blender_camera_frames_like_vtk(blender, size: tuple[int, int]) -> None:
    bpy = blender
    scene, m = _sized_scene(bpy, size)
    obj = set_vtk_camera(scene, CAM, m, bounds_mm=BOX)
    rng = np.random.default_rng(3)
    pts = np.asarray(CAM.focal_point) + rng.uniform(-30, 30, size=(50, 3))
    got = _blender_project(bpy, scene, obj, pts, m)
    np.testing.assert_allclose(got[:, :2], project_vtk(pts, CAM, *size), atol=1e-3)
    assert obj.data.sensor_fit == "VERTICAL"
    assert math.isclose(obj.data.angle_y, math.radians(30), rel_tol=1e-6)
    assert scene.camera == obj
    # Reused, not duplicated.
    again = set_vtk_camera(scene, SEED_CAMERA, m)
    assert again == obj and len(bpy.data.cameras) == 1


def test_clip_range_keeps_a_millimetre_scene(blender) -> None:
    """With a root of scale 1 (a scene kept in mm) the default clip_end of 100 would cut."""
    from mathutils import Matrix

    scene = blender.data.scenes[0]
    obj = set_vtk_camera(scene, SEED_CAMERA, Matrix.Identity(4), bounds_mm=BOX)
    dist = np.linalg.norm(np.subtract(SEED_CAMERA.position, (np.add(*BOX) / 2)))
    radius = np.linalg.norm(np.subtract(*BOX)) / 2
    assert obj.data.clip_start < dist - radius
    assert obj.data.clip_end > dist + radius
    # The same in metres.
    obj = set_vtk_camera(scene, SEED_CAMERA, Matrix.Scale(0.001, 4), bounds_mm=BOX)
    assert obj.data.clip_start < (dist - radius) / 1000
    assert obj.data.clip_end > (dist + radius) / 1000


@pytest.mark.parametrize("size", [(96, 96), (120, 60), (50, 110)])
def test_frame_bounds_camera_keeps_the_box_in_view(blender, size: tuple[int, int]) -> None:
    bpy = blender
    scene, m = _sized_scene(bpy, size)
    obj = frame_bounds_camera(scene, *BOX, m)
    px = _blender_project(bpy, scene, obj, _corners(BOX), m)
    assert (px[:, 0] > 0).all() and (px[:, 0] < size[0]).all()
    assert (px[:, 1] > 0).all() and (px[:, 1] < size[1]).all()
    assert (px[:, 2] > obj.data.clip_start).all() and (px[:, 2] < obj.data.clip_end).all()
    # Not absurdly loose either: the box spans a good part of the tighter image side.
    span = np.ptp(px[:, :2], axis=0) / np.asarray(size)
    assert span.max() > 0.4


# --- a real render against the real VTK --------------------------------------------------------


def _sphere_vdb(path: Path, centre_mm, radius_mm: float, voxel: float = 0.25) -> None:
    from label_volumes.convert.vdb import openvdb

    vdb = openvdb()
    c = np.asarray(centre_mm) / voxel
    n = math.ceil((radius_mm + 1.0) / voxel) + 1
    i0 = np.floor(c).astype(int) - n
    ijk = np.stack(np.meshgrid(*(np.arange(a, a + 2 * n + 1) for a in i0), indexing="ij"), -1)
    r = np.linalg.norm(ijk * voxel - np.asarray(centre_mm), axis=-1)
    a = np.clip((radius_mm - r) / voxel + 0.5, 0.0, 1.0)
    g = vdb.FloatGrid()
    g.copyFromArray(
        np.ascontiguousarray(a, dtype=np.float32), ijk=tuple(int(v) for v in i0), tolerance=1e-4
    )
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.name = "density"
    g.transform = vdb.createLinearTransform(np.diag([voxel, voxel, voxel, 1.0]).tolist())
    vdb.write(str(path), grids=[g])


def _absorbing_material(bpy, sigma: float):
    mat = bpy.data.materials.new("blob")
    nt = mat.node_tree  # Blender 5 always gives materials a node tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    pv = nt.nodes.new("ShaderNodeVolumePrincipled")
    pv.inputs["Color"].default_value = (0, 0, 0, 1)
    pv.inputs["Absorption Color"].default_value = (0, 0, 0, 1)
    pv.inputs["Density"].default_value = sigma
    pv.inputs["Density Attribute"].default_value = "density"
    pv.inputs["Emission Strength"].default_value = 0.0
    nt.links.new(pv.outputs["Volume"], out.inputs["Volume"])
    return mat


@pytest.mark.render
@pytest.mark.parametrize("size", [(96, 96), (96, 64)])
def test_rendered_blob_lands_where_vtk_projects_it(blender, tmp_path: Path, size) -> None:
    from label_volumes.addon.plan.jobs import RenderSettings
    from label_volumes.addon.render.settings import configure_render
    from label_volumes.addon.render.still import render_still

    bpy = blender
    scene = bpy.data.scenes[0]
    m = _root_matrix()
    root = bpy.data.objects.new("atlas root", None)
    scene.collection.objects.link(root)
    root.matrix_world = m
    _sphere_vdb(tmp_path / "blob.vdb", BLOB_MM, 3.0)
    vol = bpy.data.volumes.new("blob")
    vol.filepath = str(tmp_path / "blob.vdb")
    vol.grids.load()
    assert vol.grids.is_loaded, vol.grids.error_message
    vol.materials.append(_absorbing_material(bpy, 2.0))
    obj = bpy.data.objects.new("blob", vol)
    scene.collection.objects.link(obj)
    obj.parent = root  # matrix_parent_inverse stays identity: atlas mm in the root's space

    configure_render(scene, RenderSettings(preset="draft", size=size, samples=4))
    set_vtk_camera(scene, CAM, m, bounds_mm=BOX)
    out = render_still(scene, tmp_path / "blob.png")

    img = bpy.data.images.load(str(out))
    w, h = img.size
    px = np.array(img.pixels[:], dtype=np.float64).reshape(h, w, -1)[::-1, :, :3]  # top row first
    weight = 1.0 - px.mean(axis=-1)
    weight[weight < 0.02] = 0.0
    assert weight.sum() > 5, "the blob is not visible"
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    centroid = np.array([(weight * xs).sum(), (weight * ys).sum()]) / weight.sum()
    want = _vtk_project(CAM, np.array([BLOB_MM]), w, h)[0]
    # Off-centre, so a flipped or mirrored axis cannot pass.
    assert np.linalg.norm(want - np.array([w, h]) / 2) > 12
    assert np.linalg.norm(centroid - want) < 1.5, (centroid, want)

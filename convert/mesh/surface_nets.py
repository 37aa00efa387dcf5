"""VTK's side of the meshes: surface nets over all labels, windowed-sinc smoothing, decimation.

Numpy arrays in, numpy arrays out (points in voxel index coordinates); :mod:`.extract` and
:mod:`.split` do the rest. Traps handled here: ``vtkSurfaceNets3D`` must be given every
label explicitly (left to itself it extracts only some), and its own smoothing shrinks small
structures (5-12 %) and opens cracks, so it is off and ``vtkWindowedSincPolyDataFilter``
smooths the shared mesh. Imported only when meshes are made (the converter's grids need no
VTK filters).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkCommonCore import vtkPoints, vtkSMPTools
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkImageData, vtkPolyData
from vtkmodules.vtkFiltersCore import (
    vtkDecimatePro,
    vtkSurfaceNets3D,
    vtkWindowedSincPolyDataFilter,
)


def use_all_cores() -> None:
    """Let VTK's threaded filters (surface nets, windowed sinc) use every core.

    The VTK wheels start on the ``Sequential`` backend; ``STDThread`` is built in. A backend the
    user chose (``VTK_SMP_BACKEND_IN_USE``) is kept, and so is ``VTK_SMP_MAX_THREADS``.
    """
    if not os.environ.get("VTK_SMP_BACKEND_IN_USE") and vtkSMPTools.GetBackend() == "Sequential":
        vtkSMPTools.SetBackend("STDThread")


def label_surfaces(
    labels: np.ndarray, wanted: Sequence[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unsmoothed interfaces of ``wanted`` labels: points (N, 3) float32 in index space, quads
    (M, 4) int64 and label pairs (M, 2) int64 (the first label is on the side the normal
    leaves)."""
    use_all_cores()
    image = vtkImageData()
    image.SetDimensions(*labels.shape)
    if labels.dtype.kind == "u" and labels.dtype.itemsize == 4:
        # VTK wraps uint32 scalars poorly in SetLabel's doubles; one copy, in VTK's order
        labels = labels.astype(np.int64, order="F")
    flat = np.ravel(labels, order="F")
    image.GetPointData().SetScalars(nps.numpy_to_vtk(flat, deep=False))
    nets = vtkSurfaceNets3D()
    nets.SetInputData(image)
    nets.SetNumberOfLabels(len(wanted))
    for n, label in enumerate(wanted):
        nets.SetLabel(n, float(label))
    nets.SetBackgroundLabel(0)
    nets.SmoothingOff()
    nets.SetOutputMeshTypeToQuads()
    nets.Update()
    mesh = nets.GetOutput()
    if not mesh.GetNumberOfCells():
        return np.zeros((0, 3), np.float32), np.zeros((0, 4), np.int64), np.zeros((0, 2), np.int64)
    # views where VTK's types are already ours (no copies of millions of rows)
    points = np.asarray(nps.vtk_to_numpy(mesh.GetPoints().GetData()), dtype=np.float32)
    quads = np.asarray(nps.vtk_to_numpy(mesh.GetPolys().GetConnectivityArray()), np.int64)
    pairs = nps.vtk_to_numpy(mesh.GetCellData().GetArray("BoundaryLabels"))
    return points, quads.reshape(-1, 4), np.asarray(pairs, np.int64).reshape(-1, 2)


def smooth(points: np.ndarray, quads: np.ndarray, iterations: int, pass_band: float) -> np.ndarray:
    """Windowed-sinc smoothing of the whole quad mesh: new points (N, 3) float32.

    Junctions of three structures move along their line (non-manifold smoothing), the field's
    border stays put. VTK runs the iterations on every core (:func:`use_all_cores`); it releases
    the GIL, but Python work beside it slows every iteration (its threads wait for each other),
    so callers run their own work before or after.
    """
    if not iterations or not len(quads):
        return points
    use_all_cores()
    return _sinc(points, quads, iterations, pass_band)


def _polydata(points: np.ndarray, faces: np.ndarray, deep: bool = True) -> vtkPolyData:
    """A VTK mesh of points (N, 3) and faces (M, k) of k corners each: deep copies, or with
    ``deep=False`` views of the arrays (VTK's wrappers keep the arrays alive)."""
    poly = vtkPolyData()
    vp = vtkPoints()
    vp.SetData(nps.numpy_to_vtk(np.ascontiguousarray(points, np.float32), deep=deep))
    poly.SetPoints(vp)
    cells = vtkCellArray()
    connectivity = np.ascontiguousarray(faces.ravel(), np.int64)
    cells.SetData(faces.shape[1], nps.numpy_to_vtkIdTypeArray(connectivity, deep=deep))
    poly.SetPolys(cells)
    return poly


def _sinc(points: np.ndarray, quads: np.ndarray, iterations: int, pass_band: float) -> np.ndarray:
    """``vtkWindowedSincPolyDataFilter`` on a quad mesh given as arrays; the new points."""
    points = np.ascontiguousarray(points, np.float32)  # VTK reads these two arrays in place
    quads = np.ascontiguousarray(quads, np.int64)
    sinc = vtkWindowedSincPolyDataFilter()
    sinc.SetInputData(_polydata(points, quads, deep=False))
    sinc.SetNumberOfIterations(iterations)
    sinc.SetPassBand(pass_band)
    sinc.NonManifoldSmoothingOn()  # junctions of three structures move along their line
    sinc.NormalizeCoordinatesOn()  # its gain, a hair under 1, then keeps the mesh's centre
    sinc.BoundarySmoothingOff()  # where the field's border ends the mesh
    sinc.FeatureEdgeSmoothingOff()
    sinc.Update()
    return np.array(nps.vtk_to_numpy(sinc.GetOutput().GetPoints().GetData()), dtype=np.float32)


def decimate(
    points: np.ndarray, triangles: np.ndarray, pairs: np.ndarray, keep: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep about ``keep`` of the triangles of every interface (one label pair) on its own,
    with its border vertices fixed: the junction lines stay where they were, so neighbouring
    interfaces still meet vertex for vertex. Vertices are welded again by position."""
    key = pairs[:, 0] * (int(pairs.max()) + 1) + pairs[:, 1]
    order = np.argsort(key, kind="stable")
    key, tris, tri_pairs = key[order], triangles[order], pairs[order]
    bounds = np.flatnonzero(np.diff(key)) + 1
    out_points, out_tris, out_pairs = [], [], []
    offset = 0
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(key)], strict=True):
        patch = tris[lo:hi]
        used, inverse = np.unique(patch, return_inverse=True)
        local = inverse.reshape(-1, 3)
        pts, faces = points[used], local
        if len(local) >= 8:
            pro = vtkDecimatePro()
            pro.SetInputData(_polydata(pts, local))
            pro.SetTargetReduction(1.0 - keep)
            pro.PreserveTopologyOn()
            pro.BoundaryVertexDeletionOff()
            pro.SplittingOff()
            pro.Update()
            result = pro.GetOutput()
            if result.GetNumberOfCells():
                pts = nps.vtk_to_numpy(result.GetPoints().GetData()).astype(np.float32)
                conn = nps.vtk_to_numpy(result.GetPolys().GetConnectivityArray())
                faces = conn.reshape(-1, 3)
        out_points.append(pts)
        out_tris.append(faces + offset)
        out_pairs.append(np.repeat(tri_pairs[lo : lo + 1], len(faces), axis=0))
        offset += len(pts)
    all_points = np.concatenate(out_points)
    # weld: border vertices of neighbouring interfaces are bit-identical copies
    welded, index = np.unique(all_points, axis=0, return_inverse=True)
    all_tris = index.reshape(-1)[np.concatenate(out_tris)]
    return welded, all_tris.astype(np.uint32), np.concatenate(out_pairs)

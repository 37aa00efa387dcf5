"""Reading rendered PNGs back as numpy arrays (through VTK, independently of Blender)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_png(path: Path) -> np.ndarray:
    """An (H, W, C) uint8 array, row 0 at the top."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    scalars = image.GetPointData().GetScalars()
    a = vtk_to_numpy(scalars).reshape(h, w, scalars.GetNumberOfComponents())
    return a[::-1].copy()  # VTK's row 0 is the bottom


def srgb8(linear: float) -> float:
    """The 8-bit sRGB code of a linear value."""
    from label_volumes.convert.colors import linear_to_srgb

    return 255.0 * float(linear_to_srgb(linear))

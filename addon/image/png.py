"""PNG files as numpy arrays, through VTK's codec (a dependency of the add-on anyway).

Row 0 is the top of the picture (VTK's row 0 is the bottom). Used to crop renders exactly and
by the tests and benchmarks to read pixels independently of Blender.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_png(path: str | Path) -> np.ndarray:
    """The image as an (H, W, C) uint8 or uint16 array, row 0 at the top.

    Raises OSError where the file is missing or not a PNG.
    """
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    reader = vtkPNGReader()
    if not Path(path).is_file() or not reader.CanReadFile(str(path)):
        raise OSError(f"not a readable PNG file: {path}")
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    scalars = image.GetPointData().GetScalars()
    a = vtk_to_numpy(scalars).reshape(h, w, scalars.GetNumberOfComponents())
    return a[::-1].copy()


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an (H, W, C) uint8 or uint16 array (row 0 at the top) as a PNG."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter

    a = np.ascontiguousarray(image[::-1])
    h, w, channels = a.shape
    data = vtkImageData()
    data.SetDimensions(w, h, 1)
    scalars = numpy_to_vtk(a.reshape(-1, channels), deep=True)
    scalars.SetNumberOfComponents(channels)
    data.GetPointData().SetScalars(scalars)
    writer = vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    writer.Write()


def to_levels(image: np.ndarray) -> np.ndarray:
    """RGB as float64 in 8-bit levels (0..255; 16-bit images are scaled)."""
    scale = 255.0 / 65535.0 if image.dtype == np.uint16 else 1.0
    return image[..., :3].astype(np.float64) * scale


def png_complete(path: str | Path) -> bool:
    """Whether the file is a whole PNG: the signature, then chunks whose lengths and CRCs hold,
    up to and including IEND (a write cut short by a full disk fails this)."""
    import zlib

    try:
        data = Path(path).read_bytes()
    except OSError:
        return False
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return False
    at = 8
    while at + 12 <= len(data):
        length = int.from_bytes(data[at : at + 4], "big")
        kind = data[at + 4 : at + 8]
        end = at + 12 + length
        if end > len(data):
            return False
        crc = int.from_bytes(data[end - 4 : end], "big")
        if zlib.crc32(data[at + 4 : end - 4]) != crc:
            return False
        if kind == b"IEND":
            return True
        at = end
    return False

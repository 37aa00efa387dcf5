"""VTK XML image data (``.vti``).

``vtkXMLImageDataReader`` reads the data and the ``Direction`` attribute correctly; the
geometry is still parsed here (as for every format), folding a non-zero ``WholeExtent`` start
into the origin. The space is ``unknown``: VTK files do not say which one they use.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._common import Raw, floats


def read_vti(path: Path) -> Raw:
    """VTK XML image data .vti: geometry from the ImageData element, voxels via VTK.

    Raises:
        InputError: for a file that is not VTK XML image data, an empty extent, or data VTK
            cannot read.
    """
    with path.open("rb") as f:
        head = f.read(1 << 16).decode("latin-1")
    file_match = re.search(r"<VTKFile\b[^>]*\btype\s*=\s*\"(\w+)\"", head)
    element = re.search(r"<ImageData\b([^>]*)>", head)
    if file_match is None or file_match.group(1) != "ImageData" or element is None:
        raise InputError(f"{path}: not a VTK XML image data file (no <ImageData> element)")
    attrs = dict(re.findall(r"(\w+)\s*=\s*\"([^\"]*)\"", element.group(1)))
    extent = [int(v) for v in floats(attrs.get("WholeExtent", ""), 6, "WholeExtent", path)]
    origin = np.array(floats(attrs.get("Origin", "0 0 0"), 3, "Origin", path))
    spacing = np.array(floats(attrs.get("Spacing", "1 1 1"), 3, "Spacing", path))
    # vtkImageData writes its direction matrix row-major; its columns are the index axes.
    direction = np.array(
        floats(attrs.get("Direction", "1 0 0 0 1 0 0 0 1"), 9, "Direction", path)
    ).reshape(3, 3)
    dims = (extent[1] - extent[0] + 1, extent[3] - extent[2] + 1, extent[5] - extent[4] + 1)
    if any(n < 1 for n in dims):
        raise InputError(f"{path}: VTI WholeExtent {extent} is empty")
    # Index 0 of the array is extent index (x0, y0, z0): fold the start into the origin.
    origin = origin + direction @ (spacing * np.array(extent[0::2], dtype=float))

    from .vtk_io import vti_voxels  # VTK is loaded only when a file is read

    data = vti_voxels(path, dims)
    return Raw(data, spacing, origin, direction, "unknown")

"""VTK XML image data (``.vti``).

``vtkXMLImageDataReader`` reads the data and the ``Direction`` attribute correctly; the
geometry is still parsed here (as for every format), folding a non-zero ``WholeExtent`` start
into the origin. The space is ``unknown``: VTK files do not say which one they use.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._common import READING, Peak, Raw, check_fits_memory, floats, reading_bytes


def read_vti(path: Path, *, peak: Peak = READING) -> Raw:
    """VTK XML image data .vti: geometry from the ImageData element, voxels via VTK once the
    header shows that the run ``peak`` describes fits in memory.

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

    dtype, others = _point_arrays(head)
    check_fits_memory(path, math.prod(dims), dtype, peak, reading=reading_bytes(dtype) + others)
    from .vtk_io import vti_voxels  # VTK is loaded only when a file is read

    data = vti_voxels(path, dims)
    return Raw(data, spacing, origin, direction, "unknown")


#: VTK XML's names of the numeric types.
_VTK_TYPES = {
    f"{kind}{bits}": np.dtype(f"{kind[0].lower()}{bits // 8}")
    for kind in ("Int", "UInt")
    for bits in (8, 16, 32, 64)
} | {"Float32": np.dtype("f4"), "Float64": np.dtype("f8")}


def _point_arrays(head: str) -> tuple[np.dtype, float]:
    """From the header: the labels' type (the point data's scalars, else its first array;
    one byte where none is named) and the bytes per voxel of the rest that VTK reads too
    (every point array, every component)."""
    section = re.search(r"<PointData\b([^>]*)>(.*?)(</PointData>|$)", head, re.S)
    if section is None:
        return np.dtype("u1"), 0.0
    scalars = dict(re.findall(r"(\w+)\s*=\s*\"([^\"]*)\"", section.group(1))).get("Scalars")
    arrays = []
    for tag in re.findall(r"<DataArray\b([^>]*)>", section.group(2)):
        attrs = dict(re.findall(r"(\w+)\s*=\s*\"([^\"]*)\"", tag))
        dtype = _VTK_TYPES.get(attrs.get("type", ""))
        components = attrs.get("NumberOfComponents", "1")
        if dtype is not None and components.isdigit():
            arrays.append((attrs.get("Name") == scalars, dtype, max(1, int(components))))
    if not arrays:
        return np.dtype("u1"), 0.0
    dtype = next((d for named, d, _ in arrays if named), arrays[0][1])
    return dtype, float(sum(d.itemsize * n for _, d, n in arrays) - dtype.itemsize)

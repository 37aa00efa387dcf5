"""The one module that imports VTK: run a VTK image reader with its errors captured, and view
its point scalars as a numpy [i, j, k] array without copying.

The format modules import this lazily (inside their reader functions), so the format table,
the CLI and the add-on's file browser never load VTK.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkLogger, vtkObject, vtkOutputWindow, vtkStringOutputWindow
from vtkmodules.vtkIOImage import vtkMetaImageReader
from vtkmodules.vtkIOXML import vtkXMLImageDataReader

from ..errors import InputError
from ._common import fortran_volume

__all__ = ["metaimage_voxels", "vti_voxels"]


@contextmanager
def _captured_vtk_errors() -> Iterator[vtkStringOutputWindow]:
    """Route VTK's error output into a string (nothing on stderr) for the duration."""
    window = vtkStringOutputWindow()
    previous_window = vtkOutputWindow.GetInstance()
    previous_display = vtkObject.GetGlobalWarningDisplay()
    previous_verbosity = vtkLogger.GetCurrentVerbosityCutoff()
    vtkOutputWindow.SetInstance(window)
    vtkObject.GlobalWarningDisplayOn()
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    try:
        yield window
    finally:
        vtkOutputWindow.SetInstance(previous_window)
        vtkObject.SetGlobalWarningDisplay(previous_display)
        vtkLogger.SetStderrVerbosity(vtkLogger.ConvertToVerbosity(previous_verbosity))


@contextmanager
def _silenced_streams() -> Iterator[list[str]]:
    """Send what C++ code writes to the process's stdout and stderr (MetaIO's own ``std::cerr``
    lines, which bypass VTK's output window) into a list of lines instead of the terminal."""
    import sys
    import tempfile

    caught: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield caught
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            caught += sink.read().decode(errors="replace").splitlines()


def _vtk_error(window: vtkStringOutputWindow) -> str | None:
    """The first error message VTK wrote into ``window``, without its source-location noise."""
    text = window.GetOutput() or ""
    if "ERROR" not in text:
        return None
    for line in text.splitlines():
        match = re.match(r"\s*vtk\w+ \(0x[0-9a-fA-F]+\): (.+)", line)
        if match:
            return match.group(1).strip()
    return text.strip().splitlines()[0]


def _read_image(reader: Any, path: Path) -> Any:
    """Run a VTK image reader on ``path`` and return its output image, refusing on any error.

    Raises:
        InputError: with VTK's first error message (or error code), naming the file.
    """
    reader.SetFileName(str(path))
    with _captured_vtk_errors() as window, _silenced_streams() as printed:
        reader.Update()
    message = _vtk_error(window)
    if message is None and printed and reader.GetErrorCode():
        message = printed[0].strip()
    if message is None and reader.GetErrorCode():
        message = f"VTK error code {reader.GetErrorCode()}"
    if message is not None:
        raise InputError(f"{path}: cannot read the voxel data ({message})")
    return reader.GetOutput()


def _image_voxels(image: Any, path: Path, dims: tuple[int, int, int]) -> np.ndarray:
    """The point scalars of a VTK image as a zero-copy [i, j, k] view (keeps VTK's array alive).

    ``dims`` are the voxel counts the header promises; the scalars must match them exactly.

    Raises:
        InputError: when there are no scalars, several components or the wrong voxel count.
    """
    scalars = image.GetPointData().GetScalars() if image is not None else None
    if scalars is None:
        raise InputError(f"{path}: the file holds no voxel data")
    if scalars.GetNumberOfComponents() != 1:
        raise InputError(
            f"{path}: voxels have {scalars.GetNumberOfComponents()} components; a label "
            "field needs one"
        )
    nx, ny, nz = dims
    if scalars.GetNumberOfTuples() != nx * ny * nz:
        raise InputError(
            f"{path}: expected {nx * ny * nz} voxels ({nx}x{ny}x{nz}), VTK read "
            f"{scalars.GetNumberOfTuples()}: the file is damaged or truncated"
        )
    # The numpy array's base chain holds a memoryview of the vtkDataArray, keeping it alive.
    return fortran_volume(vtk_to_numpy(scalars), dims)


def metaimage_voxels(path: Path, dims: tuple[int, int, int]) -> np.ndarray:
    """The voxels of a MetaImage file (local or detached, raw or compressed), read by MetaIO.

    Raises:
        InputError: when VTK reports an error or reads another voxel count than ``dims``.
    """
    return _image_voxels(_read_image(vtkMetaImageReader(), path), path, dims)


def vti_voxels(path: Path, dims: tuple[int, int, int]) -> np.ndarray:
    """The voxels of a VTK XML image data file: its active point scalars, or its only array.

    Raises:
        InputError: on VTK errors, no point data, or several arrays none marked as scalars.
    """
    image = _read_image(vtkXMLImageDataReader(), path)
    point_data = image.GetPointData()
    if point_data.GetScalars() is None:
        if point_data.GetNumberOfArrays() == 1:
            point_data.SetActiveScalars(point_data.GetArrayName(0))
        elif point_data.GetNumberOfArrays() > 1:
            raise InputError(
                f"{path}: {point_data.GetNumberOfArrays()} point arrays and none marked as "
                "scalars: cannot tell which holds the labels"
            )
        else:
            raise InputError(f"{path}: no point data (voxel values) in the file")
    return _image_voxels(image, path, dims)

"""VTK XML image data (.vti) against VTK itself: every data mode, a non-zero extent start,
and a hand-written file's row-major Direction.

The synthetic volume (helpers.py) has distinct voxel values, anisotropic spacing, a non-zero
origin and a rotated + axis-permuted + flipped direction, so any transposed matrix, reversed
axis or misplaced origin shows up as a wrong world position or a wrong label at a known voxel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reader_volume import DIRECTION, ORIGIN, SPACING, TOL, VOXELS
from reader_volume import volume_labels as _labels
from reader_volume import volume_vti_image as _vti_reference
from reader_volume import volume_world as _expected_world

from label_volumes.convert.readers import read_label_field


@pytest.mark.parametrize("mode", ["Ascii", "Binary", "Appended"])
def test_vti_written_by_vtk(tmp_path: Path, mode: str) -> None:
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    image = _vti_reference()
    path = tmp_path / "labels.vti"
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    getattr(writer, f"SetDataModeTo{mode}")()
    writer.Write()
    lf = read_label_field(path)
    assert lf.space == "unknown"
    np.testing.assert_array_equal(lf.labels, _labels())
    x0, y0, z0 = image.GetExtent()[0::2]
    for i, j, k in VOXELS:
        world = [0.0, 0.0, 0.0]
        image.TransformIndexToPhysicalPoint([i + x0, j + y0, k + z0], world)
        np.testing.assert_allclose(lf.world_of((i, j, k))[0], world, atol=TOL)


def test_vti_hand_written_direction(tmp_path: Path) -> None:
    """An ASCII .vti written by hand: Direction is row-major, its columns the index axes."""
    path = tmp_path / "labels.vti"
    values = " ".join(str(v) for v in _labels().ravel(order="F"))
    direction = " ".join(f"{v:.17g}" for v in DIRECTION.flatten())
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
        'byte_order="LittleEndian">\n'
        f'  <ImageData WholeExtent="0 6 0 4 0 3" Origin="{" ".join(map(str, ORIGIN))}" '
        f'Spacing="{" ".join(map(str, SPACING))}" Direction="{direction}">\n'
        '    <Piece Extent="0 6 0 4 0 3">\n      <PointData Scalars="labels">\n'
        f'        <DataArray type="Int16" Name="labels" format="ascii">{values}</DataArray>\n'
        "      </PointData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n"
    )
    lf = read_label_field(path)
    np.testing.assert_array_equal(lf.labels, _labels())
    for ijk in VOXELS:
        np.testing.assert_allclose(lf.world_of(ijk)[0], _expected_world(DIRECTION, ijk), atol=TOL)

"""Generate the synthetic sample label field ``sample_labels.mha`` and ``sample_colors.txt``.

The sample is a toy "brain atlas": twelve structures with sparse label values (one above 255),
of very different sizes, nested (white matter inside a cortex shell, ventricles inside white
matter), touching (two hemispheres sharing the mid-sagittal plane, a brainstem touching the brain
from below) and two small separate blobs (the left and right caudate nuclei).

Shapes are ellipsoids defined in the image's index space, measured in millimetres (index offset
times spacing), so they look round in the world despite the anisotropic spacing. The geometry is
deliberately awkward: anisotropic spacing, a non-zero origin and a rotated, tilted direction
matrix that mirrors: index j is stored reversed (j grows towards anterior), so the
index-to-world matrix has a negative determinant, as most NIfTI atlases do. The world content is
the same as that of the right-handed layout the shapes are painted in.

The MetaImage is written with numpy and zlib only, so the output is the same bytes on every run.
Usage::

    python data/make_sample.py [--out DIR]

Tests can load this file with importlib and call :func:`make_labels`.
"""

from __future__ import annotations

import argparse
import math
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

DIMS = (96, 80, 64)
SPACING = (0.8, 0.8, 1.2)
ORIGIN = (-40.0, -35.0, 10.0)  # world of voxel (0, 0, 0) of the painted, right-handed layout
MIRRORED_AXIS = 1  # the index axis stored reversed in the file
ROTATION_Z_DEG = 20.0
TILT_X_DEG = 6.0

# Brain centre in index coordinates: on the mid-sagittal plane between voxels 47 and 48.
CENTRE_IJK = (47.5, 37.0, 36.5)
BRAIN_SEMI_AXES_MM = (30.0, 26.0, 22.0)
WHITE_MATTER_FRACTION = 0.8

LABELS_FILE = "sample_labels.mha"
COLORS_FILE = "sample_colors.txt"


class Structure(NamedTuple):
    """One label of the sample: value, snake_case name, sRGB colour (0..255) and shape.

    A NamedTuple, not a dataclass, so the file loads via importlib without ``sys.modules``.
    """

    label: int
    name: str
    rgb: tuple[int, int, int]
    shape: str


STRUCTURES: tuple[Structure, ...] = (
    Structure(2, "left_cerebral_cortex", (232, 164, 124), "left half of a 60 x 52 x 44 mm shell"),
    Structure(3, "right_cerebral_cortex", (206, 134, 176), "right half of a 60 x 52 x 44 mm shell"),
    Structure(5, "left_white_matter", (246, 240, 222), "left half of the shell's core"),
    Structure(8, "right_white_matter", (214, 226, 242), "right half of the shell's core"),
    Structure(13, "left_lateral_ventricle", (72, 108, 220), "ellipsoid, 9 x 30 x 10 mm"),
    Structure(21, "right_lateral_ventricle", (58, 172, 212), "ellipsoid, 8 x 26 x 10 mm"),
    Structure(40, "left_caudate_nucleus", (228, 82, 70), "sphere, r 3.3 mm"),
    Structure(41, "right_caudate_nucleus", (242, 172, 44), "sphere, r 2.8 mm"),
    Structure(100, "brainstem", (120, 190, 92), "vertical ellipsoid, 14 x 14 x 28 mm"),
    Structure(254, "cerebellum", (168, 118, 204), "flattened ellipsoid, 36 x 18 x 16 mm"),
    Structure(300, "corpus_callosum", (250, 222, 96), "thin plate, 24 x 28 x 5 mm"),
    Structure(1024, "pineal_gland", (222, 62, 150), "sphere, r 2.1 mm"),
)


def rotation_matrix() -> np.ndarray:
    """The painted layout's direction: a rotation about z then a small tilt about x."""
    a, b = math.radians(ROTATION_Z_DEG), math.radians(TILT_X_DEG)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0.0, math.cos(b), -math.sin(b)], [0.0, math.sin(b), math.cos(b)]])
    return rz @ rx


def direction_matrix() -> np.ndarray:
    """The file's 3x3 direction (columns are the index axes): the rotation with j reversed."""
    flip = np.ones(3)
    flip[MIRRORED_AXIS] = -1.0
    return rotation_matrix() @ np.diag(flip)


def file_origin() -> tuple[float, float, float]:
    """World mm of the file's voxel (0, 0, 0): the painted layout's last voxel along j."""
    step = rotation_matrix()[:, MIRRORED_AXIS] * SPACING[MIRRORED_AXIS]
    o = np.asarray(ORIGIN) + step * (DIMS[MIRRORED_AXIS] - 1)
    return (float(o[0]), float(o[1]), float(o[2]))


def mm_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets in mm of every voxel centre from the brain centre, along the index axes."""
    axes = [
        (np.arange(n, dtype=float) - c) * s
        for n, c, s in zip(DIMS, CENTRE_IJK, SPACING, strict=True)
    ]
    return tuple(np.meshgrid(*axes, indexing="ij"))  # type: ignore[return-value]


def ellipsoid_radius(
    grid: tuple[np.ndarray, np.ndarray, np.ndarray],
    centre_mm: tuple[float, float, float],
    semi_axes_mm: tuple[float, float, float],
) -> np.ndarray:
    """Normalised ellipsoidal radius: < 1 inside the ellipsoid, 1 on its surface."""
    terms = [((g - c) / a) ** 2 for g, c, a in zip(grid, centre_mm, semi_axes_mm, strict=True)]
    return np.sqrt(terms[0] + terms[1] + terms[2])


def paint_ellipsoid(
    labels: np.ndarray,
    grid: tuple[np.ndarray, np.ndarray, np.ndarray],
    label: int,
    centre_mm: tuple[float, float, float],
    semi_axes_mm: tuple[float, float, float],
) -> None:
    """Set the voxels inside an ellipsoid to ``label`` (later paints win)."""
    labels[ellipsoid_radius(grid, centre_mm, semi_axes_mm) < 1.0] = label


def paint_hemispheres(labels: np.ndarray, grid: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Cortex shell and white matter, split into hemispheres sharing the mid-sagittal plane.

    In the painted layout index i grows towards the patient's left, j posterior, k superior (LPS).
    """
    r = ellipsoid_radius(grid, (0.0, 0.0, 0.0), BRAIN_SEMI_AXES_MM)
    left = grid[0] > 0.0
    cortex = (r < 1.0) & (r >= WHITE_MATTER_FRACTION)
    white = r < WHITE_MATTER_FRACTION
    labels[cortex & left] = 2
    labels[cortex & ~left] = 3
    labels[white & left] = 5
    labels[white & ~left] = 8


def make_labels() -> tuple[np.ndarray, dict]:
    """The sample label array as the file stores it, indexed [i, j, k], and its geometry.

    The geometry dict has ``spacing`` and ``origin`` (3-tuples, mm) and ``direction`` (3x3, the
    columns are the world directions of the index axes), so that a voxel centre is at
    ``origin + direction @ (spacing * (i, j, k))``.
    """
    grid = mm_grid()
    labels = np.zeros(DIMS, dtype=np.int16)
    # Offsets in mm from the brain centre: +x left, +y posterior, +z superior. Left and right
    # differ slightly so that a mirrored reader shows up in the voxel counts too.
    paint_ellipsoid(labels, grid, 254, (0.0, 18.0, -22.0), (18.0, 9.0, 8.0))
    paint_ellipsoid(labels, grid, 100, (0.0, 4.0, -24.0), (7.0, 7.0, 14.0))
    paint_hemispheres(labels, grid)  # overwrites the tops: brainstem and cerebellum touch it
    paint_ellipsoid(labels, grid, 300, (0.0, 0.0, 10.5), (12.0, 14.0, 2.5))
    paint_ellipsoid(labels, grid, 13, (7.0, -2.0, 4.0), (4.5, 15.0, 5.0))
    paint_ellipsoid(labels, grid, 21, (-7.0, -2.0, 4.0), (4.0, 13.0, 5.0))
    paint_ellipsoid(labels, grid, 40, (16.0, -8.0, 2.0), (3.3, 3.3, 3.3))
    paint_ellipsoid(labels, grid, 41, (-16.0, -8.0, 2.0), (2.8, 2.8, 2.8))
    paint_ellipsoid(labels, grid, 1024, (0.0, 16.0, 2.0), (2.1, 2.1, 2.1))
    stored = np.ascontiguousarray(np.flip(labels, axis=MIRRORED_AXIS))
    geometry = {"spacing": SPACING, "origin": file_origin(), "direction": direction_matrix()}
    return stored, geometry


def fmt(values: np.ndarray | tuple[float, ...]) -> str:
    """Space-separated, shortest round-trip float text (read back bit-exactly)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def metaimage_header(geometry: dict, compressed_size: int) -> str:
    """The MetaImage header text for the label array.

    ITK's MetaImageIO writes ``TransformMatrix`` with row n = the world direction of index
    axis n, i.e. the direction matrix transposed and flattened row-major.
    """
    direction = np.asarray(geometry["direction"], dtype=float)
    lines = [
        "ObjectType = Image",
        "NDims = 3",
        "BinaryData = True",
        "BinaryDataByteOrderMSB = False",
        "CompressedData = True",
        f"CompressedDataSize = {compressed_size}",
        f"TransformMatrix = {fmt(direction.T)}",
        f"Offset = {fmt(geometry['origin'])}",
        "CenterOfRotation = 0 0 0",
        "AnatomicalOrientation = RPI",
        f"ElementSpacing = {fmt(geometry['spacing'])}",
        "DimSize = " + " ".join(str(n) for n in DIMS),
        "ElementType = MET_SHORT",
        "ElementDataFile = LOCAL",
    ]
    return "\n".join(lines) + "\n"


def write_metaimage(path: Path, labels: np.ndarray, geometry: dict) -> None:
    """Write a zlib-compressed, little-endian MET_SHORT MetaImage (x fastest)."""
    raw = np.asarray(labels, dtype="<i2").tobytes(order="F")
    data = zlib.compress(raw, 9)
    path.write_bytes(metaimage_header(geometry, len(data)).encode("ascii") + data)


def write_colors(path: Path) -> None:
    """Write the colour table: ``index,name,R,G,B`` lines, background first, no header."""
    rows = ["0,background,0,0,0"]
    rows += [f"{s.label},{s.name},{s.rgb[0]},{s.rgb[1]},{s.rgb[2]}" for s in STRUCTURES]
    path.write_text("\n".join(rows) + "\n", encoding="ascii")


def summary(labels: np.ndarray, geometry: dict) -> list[str]:
    """Markdown table rows: label, name, shape, voxel count and world centre (mm)."""
    affine = np.asarray(geometry["direction"]) @ np.diag(geometry["spacing"])
    rows = []
    for s in STRUCTURES:
        ijk = np.argwhere(labels == s.label)
        centre = np.asarray(geometry["origin"]) + affine @ ijk.mean(axis=0)
        xyz = ", ".join(f"{c + 0.0:.1f}" for c in np.round(centre, 1))
        rows.append(f"| {s.label} | `{s.name}` | {s.shape} | {len(ijk)} | ({xyz}) |")
    return rows


def main(argv: list[str] | None = None) -> None:
    """Command line: regenerate the label field and colour table into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    labels, geometry = make_labels()
    write_metaimage(args.out / LABELS_FILE, labels, geometry)
    write_colors(args.out / COLORS_FILE)
    print("\n".join(summary(labels, geometry)))


if __name__ == "__main__":
    main()

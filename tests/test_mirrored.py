"""Mirrored label fields (negative-determinant index-to-world matrices), in every format.

Most NIfTI atlases and FreeSurfer volumes are stored mirrored; Cycles renders a grid whose own
transform mirrors almost empty. The converter reverses an index axis so every grid is
right-handed, and every voxel must keep its world position: checked here against independent
readers (SimpleITK, nibabel, VTK), by rendering mirrored twins, and against a silhouette
projected with numpy alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from label_volumes.cli import main
from label_volumes.convert.manifest import read_manifest
from label_volumes.convert.pipeline import ConvertOptions, convert
from label_volumes.convert.readers import SUFFIXES

from helpers import SAMPLE_LABELS, dense, read_grids, read_png, rotation

sitk = pytest.importorskip("SimpleITK")
nib = pytest.importorskip("nibabel")
nrrd = pytest.importorskip("nrrd")

SPACING = np.array([0.6, 0.9, 1.3])
ORIGIN = np.array([12.0, -7.0, 30.0])


#: Rotated, axis-permuted and flipped along j: det = -1.
MIRRORED = (
    rotation((1, 2, 3), 0.5)
    @ np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    @ np.diag([1.0, -1.0, 1.0])
)


def _labels() -> np.ndarray:
    """Four structures of different shapes (one a single voxel), indexed [i, j, k]."""
    a = np.zeros((12, 10, 8), np.int16)
    a[1:5, 1:8, 1:6] = 1
    a[6:11, 2:4, 1:7] = 2
    a[3, 5, 6] = 3
    a[7:10, 6:9, 2:4] = 4
    return a


def _affine(direction: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = direction @ np.diag(SPACING)
    m[:3, 3] = ORIGIN
    return m


# Each writer saves _labels() with the MIRRORED geometry and returns the file and a function
# giving the world mm of index triples as an independent reader computes them.


def _write_metaimage(folder: Path):
    path = folder / "f.mha"
    img = sitk.GetImageFromArray(np.ascontiguousarray(_labels().transpose(2, 1, 0)))
    img.SetSpacing(SPACING.tolist())
    img.SetOrigin(ORIGIN.tolist())
    img.SetDirection(MIRRORED.flatten().tolist())
    sitk.WriteImage(img, str(path))
    return path, _sitk_world(path)


def _write_nrrd(folder: Path):
    path = folder / "f.nrrd"
    header = {
        "space": "left-posterior-superior",
        "space directions": (MIRRORED @ np.diag(SPACING)).T,
        "space origin": ORIGIN,
        "encoding": "gzip",
    }
    nrrd.write(str(path), _labels(), header, index_order="F")
    return path, _sitk_world(path)


def _sitk_world(path: Path):
    ref = sitk.ReadImage(str(path))
    return lambda ijk: np.array(
        [ref.TransformIndexToPhysicalPoint(tuple(map(int, v))) for v in ijk]
    )


def _write_nifti_sform(folder: Path):
    path = folder / "f.nii.gz"
    nib.save(nib.Nifti1Image(_labels(), _affine(MIRRORED)), str(path))
    return path, _nibabel_world(nib.load(str(path)).affine)


def _write_nifti_qform(folder: Path):
    path = folder / "q.nii"
    img = nib.Nifti1Image(_labels(), None)
    img.set_qform(_affine(MIRRORED), code=1)
    img.set_sform(None, code=0)
    nib.save(img, str(path))
    loaded = nib.load(str(path))
    assert loaded.header["pixdim"][0] == -1  # qfac = -1: the mirrored qform case
    assert int(loaded.header["sform_code"]) == 0
    return path, _nibabel_world(loaded.affine)


def _write_mgh(folder: Path):
    path = folder / "f.mgz"
    nib.save(nib.MGHImage(_labels().astype(np.int32), _affine(MIRRORED)), str(path))
    return path, _nibabel_world(nib.load(str(path)).affine)


def _nibabel_world(affine: np.ndarray):
    return lambda ijk: nib.affines.apply_affine(affine, np.asarray(ijk))


def _write_vti(folder: Path):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLImageDataWriter

    path = folder / "f.vti"
    image = vtkImageData()
    image.SetDimensions(*_labels().shape)
    image.SetSpacing(*SPACING)
    image.SetOrigin(*ORIGIN)
    image.SetDirectionMatrix(MIRRORED.flatten().tolist())
    scalars = numpy_to_vtk(_labels().ravel(order="F"), deep=True)
    scalars.SetName("labels")
    image.GetPointData().SetScalars(scalars)
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    assert writer.Write() == 1
    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    ref = reader.GetOutput()

    def world_of(ijk: np.ndarray) -> np.ndarray:
        out = []
        for v in ijk:
            xyz = [0.0, 0.0, 0.0]
            ref.TransformIndexToPhysicalPoint([int(c) for c in v], xyz)
            out.append(xyz)
        return np.array(out)

    return path, world_of


WRITERS = {
    "metaimage": _write_metaimage,
    "nrrd": _write_nrrd,
    "nifti-sform": _write_nifti_sform,
    "nifti-qform-qfac-1": _write_nifti_qform,
    "vti": _write_vti,
    "mgh": _write_mgh,
}


def _grid_world(grid, threshold: float = 0.5) -> np.ndarray:
    """World mm of the grid's voxels above ``threshold``, through the grid's own transform."""
    values, lo = dense(grid)
    ijk = np.argwhere(values > threshold) + np.asarray(lo)
    return np.array([grid.transform.indexToWorld(tuple(map(int, v))) for v in ijk])


def _grid_determinant(grid) -> float:
    t = grid.transform
    o = np.array(t.indexToWorld((0, 0, 0)))
    m = np.array([np.array(t.indexToWorld(e)) - o for e in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]).T
    return float(np.linalg.det(m))


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    a = np.round(np.asarray(a, float), 4)
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_mirrored_field_keeps_every_voxel_where_an_independent_reader_puts_it(tmp_path, fmt):
    if fmt == "mgh" and ".mgz" not in SUFFIXES:
        pytest.fail("the MGH reader is missing")
    path, world_of = WRITERS[fmt](tmp_path)
    result = convert(path, tmp_path / "out", ConvertOptions(smooth=0.0))
    labels = _labels()
    assert [s.label for s in result.manifest.structures] == [1, 2, 3, 4]
    for s in result.manifest.structures:
        (grid,) = read_grids(tmp_path / "out" / s.file)
        assert _grid_determinant(grid) > 0, fmt
        want = world_of(np.argwhere(labels == s.label))
        got = _grid_world(grid)
        assert len(got) == s.voxel_count == len(want)
        np.testing.assert_allclose(_sorted_rows(got), _sorted_rows(want), atol=2e-4)
        np.testing.assert_allclose(s.bbox_world, [want.min(0), want.max(0)], atol=1e-4)
    data = json.loads((tmp_path / "out" / "atlas.json").read_text())
    assert data["reversed_axis"] == 0
    assert np.linalg.det(np.asarray(data["index_to_world"])[:3, :3]) > 0
    assert np.linalg.det(np.asarray(data["file_index_to_world"])[:3, :3]) < 0


def test_right_handed_field_is_left_as_the_file_stores_it(tmp_path):
    path = tmp_path / "pos.nii.gz"
    proper = MIRRORED @ np.diag([1.0, -1.0, 1.0])
    nib.save(nib.Nifti1Image(_labels(), _affine(proper)), str(path))
    result = convert(path, tmp_path / "out", ConvertOptions(smooth=0.0))
    assert result.manifest.reversed_axis is None
    np.testing.assert_allclose(result.manifest.index_to_world, _affine(proper), atol=1e-6)
    np.testing.assert_allclose(result.manifest.file_index_to_world, _affine(proper), atol=1e-6)


def test_folder_of_an_older_converter_is_refused_with_one_line(tmp_path):
    convert(SAMPLE_LABELS, tmp_path / "out")
    manifest = tmp_path / "out" / "atlas.json"
    data = json.loads(manifest.read_text())
    data["schema_version"] = 1
    manifest.write_text(json.dumps(data))
    from label_volumes.convert.errors import InputError

    with pytest.raises(InputError, match=r"older Label Volumes .*convert the label field again"):
        read_manifest(tmp_path / "out")


def test_cache_key_changes_with_the_schema_version(monkeypatch, sample_labels):
    from label_volumes.convert import cache

    first = cache.cache_folder(sample_labels)
    monkeypatch.setattr(cache, "SCHEMA_VERSION", 99)
    assert cache.cache_folder(sample_labels) != first


# --------------------------------------------------------------------------- renders


def _twins(folder: Path) -> tuple[Path, Path]:
    """A right-handed NIfTI and its mirrored twin: the same world content, j stored reversed."""
    a = np.zeros((40, 36, 32), np.int16)
    a[8:30, 6:28, 6:26] = 1
    a[12:20, 18:26, 10:18] = 2  # off-centre core: a mirrored placement would show
    a[22:34, 4:10, 20:28] = 3
    proper = rotation((0.3, -1, 0.2), 0.7)
    m = np.eye(4)
    m[:3, :3] = proper
    m[:3, 3] = -proper @ ((np.array(a.shape) - 1) / 2)  # the array's centre at world 0
    flip = np.eye(4)
    flip[1, 1], flip[1, 3] = -1.0, a.shape[1] - 1  # index j' = (n - 1) - j
    twin_m = m @ flip
    assert np.linalg.det(twin_m[:3, :3]) < 0
    pos, neg = folder / "pos.nii.gz", folder / "neg.nii.gz"
    nib.save(nib.Nifti1Image(a, m), str(pos))
    nib.save(nib.Nifti1Image(np.ascontiguousarray(a[:, ::-1, :]), twin_m), str(neg))
    return pos, neg


CAMERA = (
    "--camera-position", "60", "-110", "40", "--camera-focal-point", "0", "0", "0",
    "--camera-view-up", "0", "0", "1", "--camera-view-angle", "30",
)  # fmt: skip


def _render(capsys, source: Path, out: Path, *extra: str) -> np.ndarray:
    code = main(["render", str(source), "-o", str(out), "--size", "96", "96", *extra])
    _, err = capsys.readouterr()
    assert code == 0, err
    return read_png(out)[..., :3].astype(float)


@pytest.mark.render
def test_mirrored_twin_renders_the_same_picture(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    table = tmp_path / "t.txt"
    table.write_text("1,box,230,60,40\n2,core,40,80,230\n3,slab,60,200,90\n")
    pos, neg = _twins(tmp_path)
    look = ("--colors", str(table), "--opacity", "0.08", *CAMERA)
    a = _render(capsys, pos, tmp_path / "pos.png", *look)
    b = _render(capsys, neg, tmp_path / "neg.png", *look)
    coloured = np.abs(a - 255).max(-1) > 10
    assert coloured.sum() > 1000  # not an empty picture (measured: 1,263 px)
    # the picture is asymmetric, so a mirrored placement would be caught (measured 3.5)
    assert np.abs(a - a[:, ::-1]).mean() > 2.0
    diff = float(np.abs(a - b).mean())
    print(f"mirrored twin: {int(coloured.sum())} coloured px, mean difference {diff:.3f}/255")
    assert diff < 2.0


def _vtk_camera_silhouette(
    world: np.ndarray, spacing, direction, position, focal, view_up, angle_deg, size
) -> np.ndarray:
    """Pixels covered by voxel boxes (world centres), projected by VTK's camera model in numpy.

    Each voxel is sampled at 4^3 points across its box; a pixel is covered where a point lands
    in it. VTK: the view angle is the vertical field of view; image row 0 is the top.
    """
    w, h = size
    position, focal = np.asarray(position, float), np.asarray(focal, float)
    d = (focal - position) / np.linalg.norm(focal - position)
    right = np.cross(d, view_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    f = (h / 2) / np.tan(np.radians(angle_deg) / 2)
    offsets = (np.arange(4) + 0.5) / 4 - 0.5
    sub = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), -1).reshape(-1, 3)
    steps = sub * np.asarray(spacing) @ np.asarray(direction).T
    mask = np.zeros((h, w), bool)
    for step in steps:
        v = world + step - position
        z = v @ d
        x = w / 2 + f * (v @ right) / z
        y = h / 2 - f * (v @ up) / z
        cols, rows = np.floor(x).astype(int), np.floor(y).astype(int)
        ok = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
        mask[rows[ok], cols[ok]] = True
    return mask


@pytest.mark.render
def test_render_covers_the_silhouette_projected_with_numpy(tmp_path, capsys, monkeypatch):
    """The mirrored, rotated sample: render vs the labelled voxels through VTK's camera model."""
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    header = SAMPLE_LABELS.read_bytes()[:800].decode("latin-1")
    assert "TransformMatrix" in header
    image = sitk.ReadImage(str(SAMPLE_LABELS))
    direction = np.array(image.GetDirection()).reshape(3, 3)
    assert np.linalg.det(direction) < 0  # the sample is stored mirrored
    labels = sitk.GetArrayFromImage(image).transpose(2, 1, 0)
    ijk = np.argwhere(labels > 0)
    world = np.asarray(image.GetOrigin()) + (ijk * np.asarray(image.GetSpacing())) @ direction.T
    position, focal, up, angle = (70.0, -120.0, 110.0), (-12.8, 2.8, 48.8), (0, 0, 1), 35.0
    camera = (
        "--camera-position", *map(str, position), "--camera-focal-point", *map(str, focal),
        "--camera-view-up", *map(str, up), "--camera-view-angle", str(angle),
    )  # fmt: skip
    rendered = _render(capsys, SAMPLE_LABELS, tmp_path / "s.png", *camera, "--opacity", "0.9")
    drawn = np.abs(rendered - 255).max(-1) > 40
    expected = _vtk_camera_silhouette(
        world, image.GetSpacing(), direction, position, focal, up, angle, (96, 96)
    )
    iou = (drawn & expected).sum() / (drawn | expected).sum()
    print(
        f"silhouette: {int(expected.sum())} px projected, {int(drawn.sum())} drawn, IoU {iou:.3f}"
    )
    assert expected.sum() > 1500
    assert iou >= 0.9

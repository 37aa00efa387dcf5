"""Runs too large for the machine (issue 19): a conversion or mesh run whose estimated peak
exceeds the memory available is refused in one line (the file, the estimate and the memory
available in GB, what to do), exit code 1, nothing written, instead of being killed by the
kernel. Every reader checks its header before reading the voxels; the converter and the
meshes check the labelled voxels once read (``convert/readers/_common.py``, ``Peak``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from label_volumes import api
from label_volumes.convert.errors import ArgumentError, InputError
from label_volumes.convert.grids.density import group_voxels
from label_volumes.convert.mesh.export import MESH_PEAK, MeshOptions
from label_volumes.convert.pipeline import CONVERT_PEAK, ConvertOptions, conversion_peak
from label_volumes.convert.readers import _common, read_label_field

nib = pytest.importorskip("nibabel")

MB = 1_000_000
#: i, j, k: 1,048,576 voxels, 2.1 MB as uint16, more than the 1 MB the tests leave.
SHAPE = (128, 128, 64)


def blocks(shape: tuple[int, int, int] = SHAPE, dtype=np.uint16) -> np.ndarray:
    """Every voxel labelled: blocks of 32^3 voxels, labels 1 .. 32, indexed [i, j, k]."""
    i, j, k = np.indices(shape)
    return (1 + i // 32 + 4 * (j // 32) + 16 * (k // 32)).astype(dtype)


# --- a file of each format, written by an independent writer --------------------------------


def _mha(folder: Path, a: np.ndarray, compressed: bool = False) -> Path:
    sitk = pytest.importorskip("SimpleITK")
    path = folder / "field.mha"
    sitk.WriteImage(sitk.GetImageFromArray(a.transpose(2, 1, 0).copy()), str(path),
                    useCompression=compressed)  # fmt: skip
    return path


def _nrrd(folder: Path, a: np.ndarray, encoding: str = "raw") -> Path:
    nrrd = pytest.importorskip("nrrd")
    path = folder / "field.nrrd"
    nrrd.write(str(path), a, {"encoding": encoding})
    return path


def _nifti(folder: Path, a: np.ndarray, name: str = "field.nii") -> Path:
    path = folder / name
    nib.save(nib.Nifti1Image(a, np.eye(4)), str(path))
    return path


def _mgh(folder: Path, a: np.ndarray, name: str = "field.mgz") -> Path:
    path = folder / name
    nib.save(nib.MGHImage(a.astype(np.int32), np.eye(4)), str(path))  # big-endian int32
    return path


def _vti(folder: Path, a: np.ndarray) -> Path:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    path = folder / "field.vti"
    image = vtkImageData()
    image.SetDimensions(*a.shape)
    scalars = numpy_to_vtk(a.ravel(order="F"), deep=True)
    scalars.SetName("labels")
    image.GetPointData().SetScalars(scalars)
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    writer.Write()
    return path


def _brainglobe(folder: Path, a: np.ndarray) -> Path:
    import json

    tifffile = pytest.importorskip("tifffile")
    from zarr_fixtures import write_brainglobe_classic

    atlas = write_brainglobe_classic(folder / "atlas")
    stack = a.astype(np.uint32).transpose(2, 1, 0)  # array axes: k, j, i
    tifffile.imwrite(atlas / "annotation.tiff", stack, photometric="minisblack")
    meta = json.loads((atlas / "metadata.json").read_text())
    (atlas / "metadata.json").write_text(json.dumps({**meta, "shape": list(stack.shape)}))
    return atlas


def _omezarr(folder: Path, a: np.ndarray) -> Path:
    pytest.importorskip("zarr")
    from zarr_fixtures import multiscales, write_ome_zarr2

    axes = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
    ms = multiscales(axes, [[1.0, 1.0, 1.0]], [[0.0, 0.0, 0.0]])
    # a slab of chunks (64 x 128 x 128: the whole level) is 2.1 MB
    return write_ome_zarr2(
        folder / "cells.ome.zarr", [a.transpose(2, 1, 0)], ms, chunks=(64, 128, 128)
    )


WRITERS = {
    "MetaImage": _mha,
    "MetaImage zlib": lambda d, a: _mha(d, a, compressed=True),
    "NRRD raw": _nrrd,
    "NRRD gzip": lambda d, a: _nrrd(d, a, "gzip"),
    "NIfTI": _nifti,
    "NIfTI gzip": lambda d, a: _nifti(d, a, "field.nii.gz"),
    "MGH": lambda d, a: _mgh(d, a, "field.mgh"),
    "MGZ": _mgh,
    "VTI": _vti,
    "BrainGlobe classic": _brainglobe,
    "OME-Zarr": _omezarr,
}


def _forbid_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every reader's voxel reading fail the test: the refusal must come first."""
    from label_volumes.convert.grids.chunked import ChunkedLabels
    from label_volumes.convert.readers import mgh, nifti, nrrd, vtk_io

    def read(*args, **kwargs):
        raise AssertionError("the voxels were read before the memory check")

    for module, name in ((nifti, "read_voxels"), (mgh, "read_voxels"), (nrrd, "_read_nrrd_data"),
                         (vtk_io, "metaimage_voxels"), (vtk_io, "vti_voxels"),
                         (ChunkedLabels, "slabs")):  # fmt: skip
        monkeypatch.setattr(module, name, read)
    try:
        import tifffile
    except ImportError:  # BrainGlobe's annotation.tiff is skipped then
        return
    monkeypatch.setattr(tifffile.TiffFile, "asarray", read)


def _fake_memory(monkeypatch: pytest.MonkeyPatch, available: int) -> None:
    monkeypatch.setattr(_common, "available_memory", lambda: available)


GB = r"\d[\d.e+-]* GB"


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_a_header_claiming_more_than_the_memory_is_refused_before_reading(
    tmp_path, monkeypatch, fmt
):
    source = WRITERS[fmt](tmp_path, blocks())
    _fake_memory(monkeypatch, MB)
    _forbid_reading(monkeypatch)
    with pytest.raises(InputError) as caught:
        api.convert(source, tmp_path / "out")
    message = str(caught.value)
    named = source / "annotation.tiff" if fmt.startswith("BrainGlobe") else source
    assert message.startswith(f"{named}: "), message
    assert "\n" not in message
    assert re.search(rf"; converting it needs about {GB} of memory, more than the 0\.001 GB "
                     "available: ", message), message  # fmt: skip
    assert "1,048,576 voxels" in message
    if fmt == "OME-Zarr":  # read chunk by chunk: its slabs of chunks are what must fit
        assert "pyramid level 0 is read in slabs of chunks of" in message
        assert "choose a coarser pyramid level (--level, --voxel-size)" in message
    else:
        assert "its header claims" in message and "--level" not in message
        assert "convert it to OME-Zarr (read chunk by chunk)" in message
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == [source.name]  # no partial output either


@pytest.mark.parametrize(
    ("write", "voxels", "at_least"),
    [
        (lambda d: _nrrd(d, blocks((32, 32, 32)), "ascii"), 32_768, 1.1e-3),  # text: 36 B each
        (lambda d: _nifti(d, blocks((56, 56, 56)).astype(np.float32)), 175_616, 1.5e-3),  # rint
        (lambda d: _mgh(d, blocks((56, 56, 56))), 175_616, 1.4e-3),  # byte-swapped: twice
    ],
)
def test_what_a_reader_holds_while_reading_is_counted(tmp_path, monkeypatch, write, voxels,
                                                      at_least):  # fmt: skip
    """The raw voxels fit in 1 MB; with what reading them holds besides, they do not."""
    source = write(tmp_path)
    _fake_memory(monkeypatch, MB)
    with pytest.raises(InputError, match=rf"its header claims {voxels:,} voxels") as caught:
        read_label_field(source)
    needed = float(re.search(r"needs about (\S+) GB", str(caught.value))[1])
    assert needed >= at_least
    assert "reading it needs about" in str(caught.value)


def test_a_run_whose_labelled_voxels_do_not_fit_is_refused_before_the_work(tmp_path, monkeypatch):
    """The header's volume fits; sorting its million labelled voxels (16 B each) does not."""
    source = _nifti(tmp_path, blocks())
    _fake_memory(monkeypatch, 5 * MB)
    with pytest.raises(InputError) as caught:
        api.convert(source, tmp_path / "out")
    message = str(caught.value)
    assert message.startswith(f"{source}: converting it needs about 0.0193 GB of memory "
                              "(1,048,576 of its 1,048,576 voxels labelled), more than the "
                              "0.0071 GB available: convert fewer structures (--labels), or "
                              "convert it to OME-Zarr"), message  # fmt: skip
    assert not (tmp_path / "out").exists()
    # what the message says to do is enough: one block of 32^3 voxels
    manifest = api.convert(source, tmp_path / "out", labels="1")
    assert [s.label for s in manifest.structures] == [1]


def test_combined_and_meshes_are_counted_and_named(tmp_path, monkeypatch):
    source = _nifti(tmp_path, blocks())
    _fake_memory(monkeypatch, 18 * MB)
    api.convert(source, tmp_path / "grids")  # 19.3 MB fits 18 + the 2.1 of the labels
    with pytest.raises(InputError, match=r"about 0\.0235 GB .*, or without --combined, or conv"):
        api.convert(source, tmp_path / "out", combined=True)
    with pytest.raises(InputError, match=r"--combined, or without --meshes \(label-volumes mesh"):
        api.convert(source, tmp_path / "out", combined=True, meshes="glb")
    assert not (tmp_path / "out").exists()


def test_the_estimates_of_runs_in_parts_take_the_larger(tmp_path):
    both = conversion_peak(ConvertOptions(combined=True, meshes=MeshOptions()))
    voxels, uint32 = 1000, np.dtype(np.uint32)
    grids = (4 + CONVERT_PEAK.per_voxel) * voxels + (CONVERT_PEAK.per_labelled + 4) * 10
    assert both.estimate(voxels, uint32, 10) == max(
        int(grids), MESH_PEAK.estimate(voxels, uint32, 10)
    )
    assert conversion_peak(ConvertOptions()) == CONVERT_PEAK


@pytest.mark.parametrize(("available", "says"), [(MB, "its header claims"), (5 * MB, "labelled")])
def test_a_mesh_run_too_large_is_refused(tmp_path, monkeypatch, available, says):
    source = _nifti(tmp_path, blocks())
    _fake_memory(monkeypatch, available)
    with pytest.raises(InputError) as caught:
        api.mesh(source, tmp_path / "out.glb")
    message = str(caught.value)
    assert message.startswith(f"{source}: ") and "\n" not in message
    assert re.search(rf"meshing it needs about {GB} of memory", message) and says in message
    if available > MB:
        assert "mesh fewer structures (--labels)" in message
    assert [p.name for p in tmp_path.iterdir()] == [source.name]


def test_a_brainglobe_v3_atlas_is_not_told_to_choose_a_level(tmp_path, monkeypatch):
    """BrainGlobe version 3 reads the pyramid level of its resolution: no --level to give."""
    pytest.importorskip("zarr")
    from zarr_fixtures import write_brainglobe_v3

    atlas = write_brainglobe_v3(tmp_path / "bg")
    _fake_memory(monkeypatch, 10)
    with pytest.raises(
        InputError, match=r"annotations_compressed\.ome\.zarr: pyramid level"
    ) as caught:
        api.convert(atlas, tmp_path / "out")
    assert "--level" not in str(caught.value) and "use a larger machine" in str(caught.value)
    assert not (tmp_path / "out").exists()


def test_a_normal_small_file_converts_when_memory_is_ample(tmp_path):
    assert _common.available_memory() > 100 * MB  # the machine's own figure
    source = _nifti(tmp_path, blocks((48, 40, 32)))
    manifest = api.convert(source, tmp_path / "out")
    assert len(manifest.structures) == 2 * 2 * 1
    assert (tmp_path / "out" / "atlas.json").is_file()


# --- the command line, and the environment variable that fakes the memory ------------------


def _cli(tmp_path: Path, source: Path, available: str) -> subprocess.CompletedProcess:
    import os

    env = {**os.environ, _common.AVAILABLE_MEMORY_ENV: available}
    cmd = [
        sys.executable,
        "-m",
        "label_volumes",
        "convert",
        str(source),
        "-o",
        str(tmp_path / "out"),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


def test_the_command_line_refuses_in_one_line_with_exit_code_1(tmp_path):
    source = _nifti(tmp_path, blocks())
    done = _cli(tmp_path, source, str(MB))
    assert done.returncode == 1, done.stderr
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert re.fullmatch(
        rf"label-volumes: error: {re.escape(str(source))}: its header claims 1,048,576 voxels "
        rf"\(0\.0021 GB\); converting it needs about 0\.00252 GB of memory, more than the 0\.001 "
        r"GB available: convert it to OME-Zarr \(read chunk by chunk\), or use a larger machine "
        r"\(or its header is damaged\)",
        lines[0],
    ), lines[0]
    assert [p.name for p in tmp_path.iterdir()] == [source.name]


def test_a_malformed_memory_variable_is_an_argument_error(tmp_path, monkeypatch):
    monkeypatch.setenv(_common.AVAILABLE_MEMORY_ENV, "2GB")
    with pytest.raises(ArgumentError, match=r"LABEL_VOLUMES_AVAILABLE_MEMORY_BYTES='2GB' is not"):
        _common.available_memory()
    done = _cli(tmp_path, _nifti(tmp_path, blocks((8, 8, 8))), "2GB")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_the_memory_variable_sets_the_memory_available(monkeypatch):
    monkeypatch.setenv(_common.AVAILABLE_MEMORY_ENV, " 123456 ")
    assert _common.available_memory() == 123456
    monkeypatch.setenv(_common.AVAILABLE_MEMORY_ENV, "")
    assert _common.available_memory() > 123456


# --- what the estimates rely on -----------------------------------------------------------


def test_grouping_only_the_labels_asked_for_gives_their_groups():
    """``convert --labels`` sorts only the voxels asked for: the same groups, also for a field
    reversed along i (a view with a negative stride) and for labels that are absent."""
    rng = np.random.default_rng(3)
    a = np.asfortranarray(rng.integers(0, 40, (30, 20, 10)).astype(np.uint16))
    wanted = {3, 17, 39, 1000}
    for labels in (a, a[::-1]):
        every = {g.label: g.flat for g in group_voxels(labels)}
        some = {g.label: g.flat for g in group_voxels(labels, wanted=wanted)}
        assert sorted(some) == [3, 17, 39]
        for label, flat in some.items():
            assert np.array_equal(np.sort(flat), np.sort(every[label]))


def test_a_compressed_stream_is_read_a_step_at_a_time(tmp_path, monkeypatch):
    """gzip reads a large request into a temporary copy first: the volume twice."""
    a = blocks((40, 30, 20))
    source = _nifti(tmp_path, a, "field.nii.gz")
    monkeypatch.setattr(_common, "READ_STEP", 1000)
    assert np.array_equal(read_label_field(source).labels, a)


def test_a_nrrd_header_whose_voxel_count_wraps_around_64_bits_is_refused(tmp_path):
    """2^32 x 2^32 voxels are 0 in numpy's int64 product: counted exactly, they are refused."""
    path = _nrrd(tmp_path, blocks((8, 8, 8)).astype(np.uint8))
    data = path.read_bytes()
    start = data.index(b"sizes: ")
    end = data.index(b"\n", start)
    path.write_bytes(data[:start] + b"sizes: 4294967296 4294967296 1" + data[end:])
    with pytest.raises(InputError, match=r"its header claims 18,446,744,073,709,551,616 voxels"):
        read_label_field(path)

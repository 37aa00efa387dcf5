"""A series is converted holding one time point at a time: each time point's voxels are let go
before the next is read (a 3D series, a 4D NIfTI read through its gzip stream, with and without
meshes), an OME-Zarr t axis is read chunk by chunk and time point after time point, and the
traced peak of a series is that of one time point's conversion."""

from __future__ import annotations

import gc
import tracemalloc
import weakref
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

from label_volumes.convert.grids import chunked
from label_volumes.convert.mesh.export import MeshOptions
from label_volumes.convert.pipeline import ConvertOptions, convert
from label_volumes.convert.readers import nifti
from label_volumes.convert.series import sources

from fields import cells, moving_cube
from zarr_fixtures import multiscales, write_ome_zarr2

T = 4


def owner(a: np.ndarray) -> np.ndarray:
    """The array that owns a view's memory."""
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


class OneAtATime:
    """Watches the arrays a reader hands out: each must be gone (nothing refers to it) by the
    time the next is read."""

    def __init__(self) -> None:
        self.seen: list[weakref.ref] = []

    def before_read(self) -> None:
        gc.collect()
        alive = [n for n, ref in enumerate(self.seen) if ref() is not None]
        assert not alive, f"time points {alive} are still held while another is read"

    def read(self, a: np.ndarray) -> np.ndarray:
        self.seen.append(weakref.ref(owner(a)))
        return a


@pytest.mark.parametrize("meshes", [None, "ply"])
def test_a_file_series_holds_one_time_point_at_a_time(tmp_path, monkeypatch, meshes):
    labels = moving_cube(count=T)
    for t in range(T):
        nib.save(nib.Nifti1Image(labels[..., t], np.eye(4)), str(tmp_path / f"s{t}.nii.gz"))
    watch, read = OneAtATime(), sources.read_label_field

    def watched(*args, **kwargs):
        watch.before_read()
        field_ = read(*args, **kwargs)
        watch.read(field_.labels)
        return field_

    monkeypatch.setattr(sources, "read_label_field", watched)
    options = ConvertOptions(meshes=MeshOptions(meshes) if meshes else None)
    convert(tmp_path / "s*.nii.gz", tmp_path / "out", options)
    assert len(watch.seen) == T


@pytest.mark.parametrize("name", ["four.nii.gz", "four.nii"])
def test_a_4d_nifti_is_read_one_volume_at_a_time_through_its_stream(tmp_path, monkeypatch, name):
    labels = moving_cube(count=T).astype(np.int16)
    nib.save(nib.Nifti1Image(labels, np.eye(4)), str(tmp_path / name))
    watch, read, sizes = OneAtATime(), nifti.read_voxels, []

    def watched(stream, dtype, count, path):
        watch.before_read()
        sizes.append(count)
        return watch.read(read(stream, dtype, count, path))

    monkeypatch.setattr(nifti, "read_voxels", watched)
    convert(tmp_path / name, tmp_path / "out")
    assert sizes == [labels[..., 0].size] * T  # a volume per read, every one read once


def test_an_omezarr_t_axis_is_read_chunk_by_chunk_a_time_point_after_another(tmp_path, monkeypatch):
    labels = moving_cube((16, 12, 8), count=T, start=(2, 2, 2), size=4)
    data = np.ascontiguousarray(labels.transpose(3, 2, 1, 0)[:, None])  # t, c, z, y, x
    axes = [{"name": "t", "type": "time"}, {"name": "c", "type": "channel"}]
    axes += [{"name": n, "type": "space"} for n in "zyx"]
    ms = multiscales(axes, [[1.0] * 5], [[0.0] * 5])
    source = write_ome_zarr2(tmp_path / "c.ome.zarr", [data], ms, chunks=(1, 1, 4, 4, 4))
    keys: list[tuple] = []
    read = chunked._read_chunk

    def watched(array, key, name, ijk):
        keys.append(key)
        return read(array, key, name, ijk)

    monkeypatch.setattr(chunked, "_read_chunk", watched)
    convert(source, tmp_path / "out")
    times = [key[0] for key in keys]
    assert all(isinstance(t, int) for t in times) and times == sorted(times)
    assert set(times) == set(range(T))
    for key in keys:  # one chunk at a time
        assert all(s.stop - s.start <= 4 for s in key[2:]) and key[1] == 0


def test_the_traced_peak_of_a_series_is_one_time_points(tmp_path):
    """numpy's allocations are traced: a series of 10 time points peaks below a time point's
    conversion (the larger of two, their threads overlap differently) plus one volume, where
    the 4D array alone would be 10 volumes."""
    n, count = 96, 10
    for t in range(count):
        frame = np.roll(cells(n, count=60, seed=1), 2 * t, axis=0).astype(np.uint32)
        nib.save(nib.Nifti1Image(frame, np.eye(4)), str(tmp_path / f"c{t}.nii"))

    def peak(source: Path, out: Path) -> int:
        gc.collect()
        tracemalloc.start()
        try:
            convert(source, out)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    one = max(peak(tmp_path / f"c{t}.nii", tmp_path / f"one{t}") for t in (0, 1))
    series = peak(tmp_path / "c*.nii", tmp_path / "series")
    volume = n**3 * 4
    assert one > volume  # the volume itself is traced
    assert series < one + volume < count * volume, (series / 1e6, one / 1e6)

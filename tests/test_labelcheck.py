"""Intensity images (MRI, CT) are refused before the heavy work; real label fields pass."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from label_volumes.convert import pipeline
from label_volumes.convert.errors import InputError
from label_volumes.convert.labelcheck import (
    INSIST_FLAG,
    MIN_REPEAT_FRACTION,
    check_label_field,
    label_statistics,
)
from label_volumes.convert.pipeline import ConvertOptions, convert

import fields
from helpers import run

nib = pytest.importorskip("nibabel")


def _save(path: Path, a: np.ndarray) -> Path:
    nib.save(nib.Nifti1Image(a, np.diag([1.0, 1.0, 1.0, 1.0])), str(path))
    return path


@pytest.fixture
def no_grouping(monkeypatch):
    """Fail the test if the conversion gets as far as grouping voxels by label."""

    def refuse(*args, **kwargs):
        raise AssertionError("the heavy work started")

    monkeypatch.setattr(pipeline, "group_voxels", refuse)


@pytest.mark.parametrize("dtype", [np.int16, np.uint8])
def test_intensity_image_is_refused_before_the_heavy_work(tmp_path, no_grouping, dtype):
    path = _save(tmp_path / "t1.nii.gz", fields.intensity_image(dtype=dtype))
    with pytest.raises(InputError) as info:
        convert(path, tmp_path / "out")
    message = str(info.value)
    # both ways out are named: "--labels" alone (the substring of "--treat-as-labels" would do)
    assert re.fullmatch(
        rf"{re.escape(str(path))}: this looks like an intensity image \(MRI/CT\), not a label "
        r"field: \d+ distinct values, and only \d+\.\d % of labelled voxels repeat their "
        r"neighbour's value \(label fields: over 30 %\)\. Choose the values with --labels, or "
        r"insist with --treat-as-labels \(label-volumes convert or mesh; then render the "
        r"converted folder\)",
        message,
    ), message
    assert not (tmp_path / "out").exists()


def test_refusal_states_the_measured_figures(tmp_path):
    a = fields.intensity_image()
    stats = label_statistics(a)
    assert stats.distinct_values == np.unique(a[a != 0]).size == 1178
    assert stats.repeat_fraction < 0.02  # measured 0.7 %
    with pytest.raises(InputError, match=r"1178 distinct values, and only 0.7 % of labelled"):
        check_label_field(a, "t1.nii")


def test_cli_refuses_with_one_line_and_insisting_converts(tmp_path, capsys):
    small = fields.intensity_image(n=24, dtype=np.uint8)
    assert label_statistics(small).looks_like_intensity
    path = _save(tmp_path / "ct.nii", small)
    code, _, err = run(capsys, "convert", str(path), "-o", str(tmp_path / "out"))
    assert code == 1
    assert err.count("\n") == 1
    assert err.startswith(f"label-volumes: error: {path}: this looks like an intensity image")
    assert not (tmp_path / "out").exists()
    code, out, err = run(capsys, "convert", str(path), "-o", str(tmp_path / "out"), INSIST_FLAG)
    assert code == 0, err
    n = np.unique(small[small != 0]).size
    assert f"wrote {n} structures" in out


def test_choosing_labels_skips_the_check(tmp_path):
    a = fields.intensity_image(n=24, dtype=np.uint8)
    path = _save(tmp_path / "ct.nii", a)
    values = np.unique(a[a != 0])[:2]
    options = ConvertOptions(labels={int(v) for v in values})
    result = convert(path, tmp_path / "out", options)
    assert [s.label for s in result.manifest.structures] == [int(v) for v in values]
    assert [s.voxel_count for s in result.manifest.structures] == [
        int((a == v).sum()) for v in values
    ]


@pytest.mark.parametrize(
    ("make", "structures", "least"),
    [
        (fields.parcellated_ball, 1200, 0.8),  # measured 0.83
        (fields.cortical_ribbon, 1000, 0.55),  # a 3-voxel ribbon: measured 0.60
        (fields.cells, 10_000, 0.65),  # measured 0.70
    ],
)
def test_real_label_fields_pass(make, structures, least):
    a = make()
    stats = check_label_field(a, "atlas.nii")
    assert stats.distinct_values == structures
    assert least <= stats.repeat_fraction
    assert stats.repeat_fraction > 1.5 * MIN_REPEAT_FRACTION


def test_atlas_of_1000_thin_parcels_converts(tmp_path):
    a = fields.cortical_ribbon(n=72, parcels_per_ring=40, rings=25, thickness=3.0)
    result = convert(_save(tmp_path / "ribbon.nii.gz", a), tmp_path / "out")
    present = np.unique(a[a != 0]).size
    assert present > 990  # a few polar parcels are empty at this size (992)
    assert len(result.manifest.structures) == present
    counts = {s.label: s.voxel_count for s in result.manifest.structures}
    assert counts[1] == int((a == 1).sum()) and sum(counts.values()) == int((a != 0).sum())


def test_seed_atlas_passes(seed_atlas):
    from label_volumes.convert.readers import read_label_field

    stats = check_label_field(read_label_field(seed_atlas / "brain_segmentation.mha").labels, "x")
    assert stats.distinct_values >= 140  # of 149: some are missed by the sampled slices
    assert stats.repeat_fraction > 0.85  # measured 0.91

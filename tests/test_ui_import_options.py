"""The import operator's conversion options (issue 17, item 10): a Labels field and a Treat As
Labels checkbox, passed to the conversion options the command line uses, and a refusal of an
intensity image worded for the panel (the operator's own options, not command-line flags),
from the one rule and the one message of convert/labelcheck.py.
"""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fields
import helpers
from helpers import FakeLayout

addon = helpers.addon  # the shared fixtures (see helpers)
loaded = helpers.loaded

nib = pytest.importorskip("nibabel")


@pytest.fixture
def intensity_file(tmp_path) -> tuple[Path, np.ndarray]:
    """A small CT-like image (212 grey levels) saved as NIfTI: what the check refuses."""
    a = fields.intensity_image(n=24, dtype=np.uint8)
    path = tmp_path / "ct.nii"
    nib.save(nib.Nifti1Image(a, np.eye(4)), str(path))
    return path, a


def _import(bpy, **kwargs):
    return bpy.ops.label_volumes.import_label_field(**kwargs)


def _atlas_labels(bpy) -> list[int]:
    root = bpy.context.scene.label_volumes.atlas
    return sorted(int(item.label) for item in root.label_volumes.structures)


def test_the_refusal_names_the_operators_own_options(addon, intensity_file, tmp_path):
    from label_volumes.convert.labelcheck import label_statistics

    bpy = addon
    path, a = intensity_file
    stats = label_statistics(a)
    with pytest.raises(RuntimeError) as error:
        _import(bpy, filepath=str(path))
    assert str(error.value) == (
        f"Error: {path}: this looks like an intensity image (MRI/CT), not a label field: "
        f"{stats.distinct_values} distinct values, and only {100 * stats.repeat_fraction:.1f} % "
        "of labelled voxels repeat their neighbour's value (label fields: over 30 %). Choose "
        "the values in the Labels field (like 1,4,10-20), or insist by ticking Treat As "
        "Labels\n"
    )
    # the options it names are the operator's own, under those very names
    rna = bpy.ops.label_volumes.import_label_field.get_rna_type().properties
    assert rna["labels"].name == "Labels" and rna["treat_as_labels"].name == "Treat As Labels"
    assert rna["labels"].type == "STRING" and rna["treat_as_labels"].type == "BOOLEAN"
    # nothing was made: no atlas, no cache folder
    assert len(bpy.data.objects) == len(bpy.data.volumes) == 0
    cache = tmp_path / "cache"
    assert not cache.exists() or list(cache.iterdir()) == []


def test_the_command_line_keeps_its_own_wording(intensity_file):
    """One rule, one message: the command line's wording is the one it always had."""
    from label_volumes.convert.errors import InputError
    from label_volumes.convert.labelcheck import check_label_field

    path, a = intensity_file
    with pytest.raises(InputError) as error:
        check_label_field(a, path)
    assert str(error.value).endswith(
        "Choose the values with --labels, or insist with --treat-as-labels (label-volumes "
        "convert or mesh; then render the converted folder)"
    )


def test_treat_as_labels_converts_the_image(addon, intensity_file):
    bpy = addon
    path, a = intensity_file
    assert _import(bpy, filepath=str(path), treat_as_labels=True) == {"FINISHED"}
    assert _atlas_labels(bpy) == np.unique(a[a != 0]).tolist()  # all 212 grey levels


def test_labels_choose_what_is_converted(addon, intensity_file):
    from label_volumes.convert.manifest import read_manifest

    bpy = addon
    path, a = intensity_file
    assert _import(bpy, filepath=str(path), labels="1,4,10-12") == {"FINISHED"}
    assert _atlas_labels(bpy) == [1, 4, 10, 11, 12]  # chosen: the check does not apply
    manifest = read_manifest(Path(bpy.context.scene.label_volumes.atlas["lv_atlas"]))
    assert {s.label: s.voxel_count for s in manifest.structures} == {
        v: int((a == v).sum()) for v in (1, 4, 10, 11, 12)
    }


def test_labels_key_the_cache_and_an_import_without_them_gets_every_structure(
    addon, sample_labels, sample_colors
):
    bpy = addon
    common = {"filepath": str(sample_labels), "color_table": str(sample_colors)}
    assert _import(bpy, labels=" 100, 300 ", **common) == {"FINISHED"}
    assert _atlas_labels(bpy) == [100, 300]
    part = Path(bpy.context.scene.label_volumes.atlas["lv_atlas"])
    assert _import(bpy, **common) == {"FINISHED"}  # no labels: the whole field, not the part
    assert len(_atlas_labels(bpy)) == 12
    assert Path(bpy.context.scene.label_volumes.atlas["lv_atlas"]) != part
    assert sum(1 for c in bpy.data.collections if "lv_atlas" in c) == 1  # replaced, not added


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,abc", "Labels: 'abc' is not a label or a range like 10-20"),
        ("20-10", "Labels: the range '20-10' runs backwards"),
        ("0,4", "Labels: 0 is the background, not a structure"),
    ],
)
def test_bad_labels_are_reported_in_the_panels_words(addon, sample_labels, text, message):
    bpy = addon
    with pytest.raises(RuntimeError) as error:
        _import(bpy, filepath=str(sample_labels), labels=text)
    assert str(error.value) == f"Error: {message}\n"
    assert len(bpy.data.objects) == 0


def test_the_file_browser_shows_both_options(addon):
    import bpy

    from label_volumes.addon.ui.operators.load import LABEL_VOLUMES_OT_import_label_field as op

    calls = []
    rna = bpy.ops.label_volumes.import_label_field.get_rna_type()
    fake = SimpleNamespace(layout=FakeLayout(calls), bl_rna=rna)
    op.draw(fake, bpy.context)
    assert ("prop", "labels") in calls and ("prop", "treat_as_labels") in calls

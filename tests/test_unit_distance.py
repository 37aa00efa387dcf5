"""The default unit distance comes from the data (issue 17, item 2): one voxel's edge (the cube
root of a voxel's volume), recorded in atlas.json, used by ``render``, ``api.render``, TOML jobs
and the panel where no unit distance is given; a render of nothing but background says so."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from label_volumes import api
from label_volumes.addon.plan.values import job_from_values
from label_volumes.convert.errors import ArgumentError, InputError
from label_volumes.convert.manifest import read_manifest

from helpers import COLORS, SAMPLE, addon, read_png, run  # noqa: F401  (addon: a fixture)

CELL_MM = 0.032  # 32 um voxels
SAMPLE_VOXEL_MM = (0.8 * 0.8 * 1.2) ** (1 / 3)  # data/README.md: ElementSpacing 0.8 0.8 1.2

#: One line, on stderr, for a render of nothing but background.
BLANK = (
    "warning: {path} shows nothing but the background: every structure hidden or clipped "
    "away, the camera looking away from the atlas, or the opacity too low for the data's scale "
    "({opacity:g} per {unit:.3g} mm here; its voxels are {voxel:.3g} mm)"
)


def write_cells(path: Path) -> Path:
    """64^3 voxels of 32 um with five blob cells (radius 5-9 voxels), labels 1..5."""
    import SimpleITK as sitk

    n = 64
    k, j, i = np.meshgrid(*[np.arange(n)] * 3, indexing="ij")
    a = np.zeros((n, n, n), np.uint16)  # SimpleITK's order: [k, j, i]
    blobs = [(20, 20, 20, 9), (44, 22, 40, 7), (30, 44, 24, 8), (46, 46, 46, 6), (18, 40, 46, 5)]
    for label, (ci, cj, ck, r) in enumerate(blobs, start=1):
        a[(i - ci) ** 2 + (j - cj) ** 2 + (k - ck) ** 2 <= r * r] = label
    img = sitk.GetImageFromArray(a)
    img.SetSpacing((CELL_MM,) * 3)
    img.SetOrigin((1.0, 2.0, 3.0))
    sitk.WriteImage(img, str(path))
    return path


@pytest.fixture(scope="module")
def cells(tmp_path_factory) -> Path:
    """The cell image converted into a folder."""
    tmp = tmp_path_factory.mktemp("cells")
    api.convert(write_cells(tmp / "cells.mha"), tmp / "atlas")
    return tmp / "atlas"


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    """The sample in data/ converted into a folder."""
    out = tmp_path_factory.mktemp("sample") / "atlas"
    api.convert(SAMPLE, out, colors=COLORS)
    return out


# --------------------------------------------------------------------------- bpy-free


def test_the_unit_distance_is_one_voxel_edge() -> None:
    from label_volumes.convert.manifest import unit_distance_of

    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m = np.eye(4)
    m[:3, :3] = rot * [0.01, 0.02, 0.04]  # columns scaled: anisotropic voxels, rotated
    m[:3, 3] = (5.0, -3.0, 100.0)
    assert unit_distance_of(m.tolist()) == pytest.approx(0.02, rel=1e-12)
    assert unit_distance_of(np.diag([0.5, 0.5, 0.5, 1.0]).tolist()) == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"^index_to_world has no volume"):
        unit_distance_of(np.diag([1.0, 0.0, 1.0, 1.0]).tolist())


def test_convert_records_it_in_the_manifest(cells, sample) -> None:
    data = json.loads((cells / "atlas.json").read_text())
    assert data["unit_distance_mm"] == pytest.approx(CELL_MM, rel=1e-9)
    assert data["schema_version"] == 3  # a new field, the same schema
    assert read_manifest(cells).unit_distance_mm == pytest.approx(CELL_MM, rel=1e-9)
    data = json.loads((sample / "atlas.json").read_text())
    assert data["unit_distance_mm"] == pytest.approx(SAMPLE_VOXEL_MM, rel=1e-9)


def test_an_older_folder_gets_it_from_its_geometry(cells, tmp_path) -> None:
    import shutil

    old = tmp_path / "old"
    shutil.copytree(cells, old)
    data = json.loads((old / "atlas.json").read_text())
    del data["unit_distance_mm"]
    (old / "atlas.json").write_text(json.dumps(data))
    assert read_manifest(old).unit_distance_mm == pytest.approx(CELL_MM, rel=1e-9)
    data["unit_distance_mm"] = -1
    (old / "atlas.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"atlas.json: unit_distance_mm must be a positive"):
        read_manifest(old)


def test_a_job_without_a_unit_distance_takes_the_atlas_own(cells, tmp_path) -> None:
    job = job_from_values({"source": cells, "output": tmp_path / "x.png"}, tmp_path, "here")
    assert job.unit_distance is None
    job = job_from_values(
        {"source": cells, "output": tmp_path / "x.png", "unit_distance": 1}, tmp_path, "here"
    )
    assert job.unit_distance == 1.0
    with pytest.raises(ArgumentError, match=r"^here: --unit-distance must be > 0 mm$"):
        job_from_values(
            {"source": cells, "output": tmp_path / "x.png", "unit_distance": 0}, tmp_path, "here"
        )


def test_help_says_where_the_default_comes_from() -> None:
    import argparse

    from label_volumes.addon.render.cli import add_render_parser

    sub = argparse.ArgumentParser().add_subparsers()
    add_render_parser(sub)
    helps = {a.dest: a.help for a in sub.choices["render"]._actions}
    assert helps["unit_distance"] == (
        "in mm (default: the atlas's voxel size, the cube root of a voxel's volume, as "
        "recorded in its atlas.json)"
    )


# --------------------------------------------------------------------------- renders


def _levels(path: Path) -> np.ndarray:
    return read_png(path)[..., :3].astype(int)


def _dark_fraction(image: np.ndarray) -> float:
    """The share of pixels clearly coloured over white (some channel under 200)."""
    return float((image.min(-1) < 200).mean())


def test_a_micrometre_cell_image_renders_visibly_by_default(cells, tmp_path, capsys) -> None:
    out = tmp_path / "cells.png"
    code, _, err = run(capsys, "render", str(cells), "-o", str(out), "--size", "96", "96",
                       "--preset", "draft")  # fmt: skip
    assert code == 0, err
    image = _levels(out)
    assert image.min() < 60  # cells 10-18 voxels across: nearly opaque
    assert 0.05 < _dark_fraction(image) < 0.6
    assert "warning" not in err


def test_the_sample_renders_visibly_through_the_api_and_toml(sample, tmp_path, capsys) -> None:
    api_png = tmp_path / "api.png"
    api.render(sample, api_png, size=(64, 64), preset="draft")
    image = _levels(api_png)
    assert image.min() < 160 and 0.1 < _dark_fraction(image) < 0.9  # mm data: as before
    toml = tmp_path / "scene.toml"
    toml.write_text(
        f'source = "{sample}"\nsize = [64, 64]\npreset = "draft"\n'
        '[[render]]\noutput = "default.png"\n'
        f'[[render]]\noutput = "explicit.png"\nunit_distance = {SAMPLE_VOXEL_MM!r}\n'
    )
    code, _, err = run(capsys, "render", "--scene", str(toml))
    assert code == 0, err
    default, explicit = _levels(tmp_path / "default.png"), _levels(tmp_path / "explicit.png")
    assert np.abs(default - explicit).max() <= 1  # the default is the voxel size
    assert np.abs(default - image).max() <= 1  # the same as api.render's
    assert "warning" not in err


def test_an_explicit_unit_distance_still_rules(sample, tmp_path, capsys) -> None:
    """--unit-distance 1 (the seed's) is not replaced by the atlas's own 0.916 mm: more
    light gets through a thicker unit."""
    outs = {}
    for name, extra in (("default", []), ("one_mm", ["--unit-distance", "1"])):
        outs[name] = tmp_path / f"{name}.png"
        code, _, err = run(capsys, "render", str(sample), "-o", str(outs[name]), "--size",
                           "48", "48", "--preset", "draft", *extra)  # fmt: skip
        assert code == 0, err
    default, one_mm = _levels(outs["default"]).sum(), _levels(outs["one_mm"]).sum()
    assert one_mm > default  # lighter: 0.25 per 1 mm absorbs less than 0.25 per 0.916 mm


@pytest.mark.parametrize(
    ("extra", "opacity", "unit"),
    [
        (["--structure", "*=hidden"], 0.25, CELL_MM),
        (["--unit-distance", "1000"], 0.25, 1000.0),  # far too thin for 32 um cells
        (["--camera-position", "1", "2", "-100", "--camera-focal-point", "1", "2", "-200",
          "--camera-view-up", "0", "1", "0"],
         0.25, CELL_MM),  # looking away from the atlas
    ],
)  # fmt: skip
def test_a_blank_render_says_so_in_one_line(cells, tmp_path, capsys, extra, opacity, unit):
    out = tmp_path / "blank.png"
    code, stdout, err = run(capsys, "render", str(cells), "-o", str(out), "--size", "48", "48",
                            "--preset", "draft", *extra)  # fmt: skip
    assert code == 0, err
    assert stdout.startswith("rendered 1 image")
    warnings = [line for line in err.splitlines() if line.startswith("warning")]
    assert warnings == [BLANK.format(path=out, opacity=opacity, unit=unit, voxel=CELL_MM)]


def test_a_transparent_blank_render_says_so_too(cells, tmp_path, capsys) -> None:
    out = tmp_path / "blank.png"
    code, _, err = run(capsys, "render", str(cells), "-o", str(out), "--size", "48", "48",
                       "--preset", "draft", "--transparent", "--structure", "*=hidden")  # fmt: skip
    assert code == 0, err
    assert read_png(out)[..., 3].max() == 0
    assert BLANK.format(path=out, opacity=0.25, unit=CELL_MM, voxel=CELL_MM) in err.splitlines()


# --------------------------------------------------------------------------- Blender data


def test_load_atlas_and_the_panel_start_at_the_atlas_own(addon, cells) -> None:  # noqa: F811
    from label_volumes.addon.scene import atlas as atlas_mod

    bpy = addon
    a = atlas_mod.load_atlas(cells)
    for obj in a.structures.values():
        assert obj["lv_unit_distance_mm"] == pytest.approx(CELL_MM, rel=1e-6)
        assert obj["lv_extinction"] == pytest.approx(-math.log(0.75) / CELL_MM, rel=1e-5)
    assert bpy.ops.label_volumes.load_atlas(directory=str(cells)) == {"FINISHED"}
    settings = bpy.context.scene.label_volumes.atlas.label_volumes
    assert settings.unit_distance == pytest.approx(CELL_MM, rel=1e-6)
    settings.opacity = 0.5  # an edit keeps the atlas's unit distance
    for obj in atlas_mod.atlas_from_root(bpy.context.scene.label_volumes.atlas).structures.values():
        assert obj["lv_unit_distance_mm"] == pytest.approx(CELL_MM, rel=1e-6)

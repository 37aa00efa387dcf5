"""Export VDB from Blender: as converted by default, or with the look edited in Blender."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from helpers import read_grids


@pytest.fixture
def edited(blender, tmp_path, monkeypatch, sample_labels, sample_colors):
    """The sample imported through the operator, then edited: a colour, a hidden structure,
    an opacity. Returns (bpy, root)."""
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    label_volumes.register()
    bpy = blender
    assert bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    ) == {"FINISHED"}
    root = bpy.context.scene.label_volumes.atlas
    items = {item.label: item for item in root.label_volumes.structures}
    items[300].color = (0.0, 0.3, 1.0)
    items[2].visible = False
    items[13].opacity = 0.6
    yield bpy, root
    label_volumes.unregister()


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "atlas.json").read_text())


def test_export_as_converted_ignores_the_edits(edited, tmp_path):
    from label_volumes.addon.scene.objects import atlas_folder

    bpy, root = edited
    out = tmp_path / "as_converted"
    assert bpy.ops.label_volumes.export_vdb(directory=str(out)) == {"FINISHED"}
    source = _manifest(atlas_folder(root))["structures"]
    exported = _manifest(out)["structures"]
    assert [(s["label"], s["color"]) for s in exported] == [
        (s["label"], s["color"]) for s in source
    ]  # every structure, the colour table's colours
    for s in source:  # each grid copied byte for byte
        assert (out / s["file"]).read_bytes() == (atlas_folder(root) / s["file"]).read_bytes()
    assert len(read_grids(out / "atlas.vdb")) == 12
    option = bpy.ops.label_volumes.export_vdb.get_rna_type().properties["edited_look"]
    assert option.default is False
    assert "Off: the atlas as converted" in option.description
    assert "hidden structures left out" in option.description


def test_export_with_the_edited_look(edited, tmp_path):
    bpy, _ = edited
    out = tmp_path / "edited"
    assert bpy.ops.label_volumes.export_vdb(directory=str(out), edited_look=True) == {"FINISHED"}
    structures = {s["label"]: s for s in _manifest(out)["structures"]}
    assert len(structures) == 11 and 2 not in structures  # the hidden cortex is left out
    assert structures[300]["color"] == pytest.approx([0.0, 0.3, 1.0], abs=1e-6)
    assert sorted(p.name for p in (out / "structures").iterdir()) == sorted(
        s["file"].split("/")[-1] for s in structures.values()
    )
    grid = read_grids(out / structures[13]["file"])[0]
    assert grid["opacity"] == pytest.approx(0.6, abs=1e-6)
    voxel = (0.8 * 0.8 * 1.2) ** (1 / 3)  # the sample's own unit distance: one voxel
    assert grid["unit_distance_mm"] == pytest.approx(voxel, rel=1e-6)
    # VTK's opacity per unit distance: transmittance 1 - 0.6 per voxel, so -ln(0.4) per voxel
    assert grid["extinction_per_mm"] == pytest.approx(-math.log(1 - 0.6) / voxel, rel=1e-5)
    assert tuple(read_grids(out / structures[300]["file"])[0]["color_srgb"]) == pytest.approx(
        (0.0, 0.3, 1.0), abs=1e-6
    )
    combined = {g.name: g for g in read_grids(out / "atlas.vdb")}
    assert len(combined) == 11 and structures[13]["name"] in combined
    assert combined[structures[13]["name"]]["opacity"] == pytest.approx(0.6, abs=1e-6)


def test_a_structure_deleted_by_hand_is_left_out_of_the_edited_look_only(edited, tmp_path):
    from test_clip import delete_like_a_user

    bpy, root = edited
    items = {item.label: item for item in root.label_volumes.structures}
    delete_like_a_user(bpy, items[300].object)
    bpy.ops.label_volumes.export_vdb(directory=str(tmp_path / "edited"), edited_look=True)
    bpy.ops.label_volumes.export_vdb(directory=str(tmp_path / "converted"))
    edited_labels = [s["label"] for s in _manifest(tmp_path / "edited")["structures"]]
    converted_labels = [s["label"] for s in _manifest(tmp_path / "converted")["structures"]]
    assert 300 in converted_labels and len(converted_labels) == 12
    assert edited_labels == [lb for lb in converted_labels if lb not in (2, 300)]  # 2: hidden


def test_export_into_a_full_folder_names_the_overwrite_option(edited, tmp_path):
    bpy, _ = edited
    out = tmp_path / "full"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    with pytest.raises(RuntimeError) as error:
        bpy.ops.label_volumes.export_vdb(directory=str(out))
    assert str(error.value) == (  # said "use --force", an option of the command line
        f"Error: export folder is not empty: {out} (turn on Overwrite to replace it)\n"
    )
    assert (out / "notes.txt").read_text() == "keep me\n"

"""``label-volumes info``: what a converted atlas or a label field holds (labels, names,
acronyms, the hierarchy, voxel counts, world bounds, units, space), as text or one JSON
document; a label field is counted without converting it, chunk by chunk where it is chunked."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from label_volumes.convert.grids.chunked import ChunkedLabels, survey
from label_volumes.convert.info import atlas_info, census
from label_volumes.convert.manifest import read_manifest
from label_volumes.convert.pipeline import ConvertOptions, convert

import fields
from helpers import COLORS, SAMPLE, SAMPLE_COLORS, SAMPLE_LABELS, run
from zarr_fixtures import multiscales, write_brainglobe_classic, write_ome_zarr3

#: The facts info gives alike for a label field and for the atlas converted from it.
SHARED_FACTS = ("dims", "spacing", "space", "units", "index_to_world", "voxel_count", "groups")


def _info_json(capsys, *args: str) -> dict:
    code, out, err = run(capsys, "info", *args, "--json")
    assert code == 0, err
    return json.loads(out)


def _assert_same_facts(a: dict, b: dict) -> None:
    a, b = json.loads(json.dumps(a)), json.loads(json.dumps(b))  # copies
    for key in SHARED_FACTS:
        if key in ("spacing", "index_to_world"):
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-12)
        else:
            assert a[key] == b[key], key
    np.testing.assert_allclose(a["bounds_world"], b["bounds_world"], rtol=0, atol=1e-9)
    assert len(a["structures"]) == len(b["structures"])
    for s, t in zip(a["structures"], b["structures"], strict=True):
        np.testing.assert_allclose(s.pop("bbox_world"), t.pop("bbox_world"), rtol=0, atol=1e-9)
        assert s == t


def test_a_label_field_gives_what_its_converted_atlas_records(tmp_path, capsys):
    """The sample is oblique and mirrored: its bounds are exact all the same."""
    out = tmp_path / "atlas"
    convert(SAMPLE_LABELS, out, ConvertOptions(colors=SAMPLE_COLORS))
    manifest = read_manifest(out)
    converted = _info_json(capsys, str(out))
    field = _info_json(capsys, SAMPLE, "--colors", COLORS)
    assert (converted["converted"], field["converted"]) == (True, False)
    assert (converted["format"], field["format"]) == ("converted atlas", "MetaImage")
    assert converted["converted_from"] == str(SAMPLE_LABELS.resolve())
    _assert_same_facts(field, converted)
    assert [(s["label"], s["name"], s["voxel_count"]) for s in converted["structures"]] == [
        (s.label, s.name, s.voxel_count) for s in manifest.structures
    ]
    assert converted["structures"][0] == {
        "label": 2, "name": "left_cerebral_cortex", "acronym": None, "parent": None,
        "id_path": None, "voxel_count": 22770,
        "bbox_world": manifest.structure(2).bbox_world,
    }  # fmt: skip
    boxes = np.array([s.bbox_world for s in manifest.structures])
    assert converted["bounds_world"] == [boxes[:, 0].min(0).tolist(), boxes[:, 1].max(0).tolist()]
    assert converted["voxel_count"] == 96 * 80 * 64 - 389134  # all but the background
    assert converted["voxel_count"] == sum(s.voxel_count for s in manifest.structures)
    facts = (converted["space"], converted["units"], converted["dims"])
    assert facts == ("LPS", "mm", [96, 80, 64])


def test_the_text_is_a_table_of_labels_with_the_atlas_facts_first(tmp_path, capsys):
    a = np.zeros((4, 3, 2), np.uint8)
    a[0, 0, 0] = 7
    a[1:4, 2, 1] = 12
    nib = pytest.importorskip("nibabel")
    path = tmp_path / "tiny.nii.gz"
    nib.save(nib.Nifti1Image(a, np.diag([0.5, 2.0, 3.0, 1.0])), str(path))
    code, out, err = run(capsys, "info", str(path))
    assert (code, err) == (0, "")
    assert out.splitlines() == [
        f"{path}: NIfTI label field, not converted",
        "4 x 3 x 2 voxels of 0.5 x 2 x 3 mm, space RAS, units mm",
        "world bounds (mm): x 0 .. 1.5, y 0 .. 4, z 0 .. 3",
        "2 structures, 4 voxels",
        "",
        "LABEL  VOXELS  X (MM)    Y (MM)  Z (MM)  NAME",
        "    7       1  0..0      0..0    0..0    label_7",
        "   12       3  0.5..1.5  4..4    3..3    label_12",
    ]


def test_a_brainglobe_atlas_shows_its_hierarchy_as_an_indented_tree(tmp_path, capsys):
    atlas = write_brainglobe_classic(tmp_path / "bg")
    code, out, err = run(capsys, "info", str(atlas))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[:2] == [
        f"{atlas}: BrainGlobe atlas label field, not converted",
        "BrainGlobe atlas test_mouse (classic layout, 10x20x40 um, orientation asr): world x "
        "right, y anterior, z superior, in mm",
    ]  # the reader's note
    assert lines[2:6] == [
        "4 x 5 x 6 voxels of 0.04 x 0.02 x 0.01 mm, space RAS, units mm",
        "world bounds (mm): x 0 .. 0.12, y 0 .. 0.05, z 0 .. 0.08",
        "5 structures, 7 voxels, 3 groups",
        "",
    ]
    header, table = lines[6], lines[7:]
    rows = [(line.split()[0], line.split()[1]) for line in table]
    assert rows == [("997", "-"), ("8", "-"), ("315", "-"), ("985", "2"), ("385", "1"),
                    ("614454277", "1"), ("3000000000", "1"), ("1009", "2")]  # fmt: skip
    assert table[4].split()[2:5] == ["0.12..0.12", "0.05..0.05", "0.08..0.08"]  # VISp's voxel
    name_at = header.index("NAME")
    assert [line[name_at:] for line in table] == [
        "root [root]",
        "  Basic cell groups and regions [grey]",
        "    Isocortex [Isocortex]",
        "      Primary motor area [MOp]",
        "      Primary visual area [VISp]",
        "      Secondary motor area, deep [MOs6x]",
        "  Beyond int32 [BIG]",
        "  fiber tracts [fiber tracts]",
    ]
    # the same as its converted atlas records
    convert(atlas, tmp_path / "out")
    _assert_same_facts(_info_json(capsys, str(atlas)), _info_json(capsys, str(tmp_path / "out")))
    doc = _info_json(capsys, str(atlas))
    assert doc["groups"][0] == {"label": 997, "name": "root", "acronym": "root", "parent": None,
                                "id_path": [997]}  # fmt: skip
    visp = next(s for s in doc["structures"] if s["label"] == 385)
    assert (visp["acronym"], visp["parent"], visp["id_path"]) == ("VISp", 315, [997, 8, 315, 385])


class _Reads:
    """A Zarr array stand-in that records the largest block read."""

    def __init__(self, data: np.ndarray, chunks: tuple[int, int, int]):
        self.data, self.shape, self.dtype, self.chunks = data, data.shape, data.dtype, chunks
        self.largest = 0

    def __getitem__(self, key):
        block = self.data[key]
        self.largest = max(self.largest, block.size)
        return block


def test_a_chunked_field_is_counted_chunk_by_chunk():
    kji = fields.cells(n=40, count=60).astype(np.uint32).transpose(2, 1, 0).copy()
    array = _Reads(kji, (8, 16, 16))
    m = np.diag([0.5, 0.25, 2.0, 1.0])
    m[:3, 3] = (10.0, -5.0, 1.0)
    found = census(ChunkedLabels(array), m)
    assert array.largest == 8 * 16 * 16  # one chunk at a time, never the volume
    expected = survey(ChunkedLabels(_Reads(kji, (8, 16, 16))))
    assert found.labels.tolist() == expected.labels.tolist()
    assert found.counts.tolist() == expected.counts.tolist()
    ijk = kji.transpose(2, 1, 0)
    for n, label in enumerate(found.labels.tolist()):
        index = np.argwhere(ijk == label)
        world = index * [0.5, 0.25, 2.0] + [10.0, -5.0, 1.0]
        np.testing.assert_allclose([found.lo[n], found.hi[n]], [world.min(0), world.max(0)])


def test_an_array_in_memory_is_counted_slab_by_slab(monkeypatch):
    import label_volumes.convert.info as info_module

    a = np.asfortranarray(fields.cells(n=48, count=30).astype(np.int32))
    seen: list[int] = []
    blocks = info_module._blocks

    def spy(labels):
        for origin, block in blocks(labels):
            seen.append(block.size)
            yield origin, block

    monkeypatch.setattr(info_module, "_blocks", spy)
    monkeypatch.setattr(info_module, "SLAB_VOXELS", 48 * 48 * 5)
    found = census(a, np.eye(4))
    assert max(seen) <= 48 * 48 * 5 and len(seen) == 10
    values, counts = np.unique(a[a != 0], return_counts=True)
    assert found.labels.tolist() == values.tolist() and found.counts.tolist() == counts.tolist()


def test_an_ome_zarr_label_image_reports_its_level_and_counts(tmp_path, capsys):
    a = np.zeros((8, 12, 16), np.uint32)
    a[2:4, 4:8, 6:10] = 3
    a[6, 10, 14] = 4_000_000_000
    axes = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
    ms = multiscales(axes, [[2.0, 1.0, 0.5], [4.0, 2.0, 1.0]], [[100.0, 50.0, 10.0]] * 2)
    path = write_ome_zarr3(tmp_path / "cells", [a, a[::2, ::2, ::2].copy()], ms)
    doc = _info_json(capsys, str(path), "--level", "0")
    assert doc["format"] == "OME-Zarr labels"
    assert doc["notes"] == [
        "cells: pyramid level 0 of 2 (16x12x8 voxels of 0.0005, 0.001, 0.002 mm), as asked "
        "(--level)"
    ]
    assert [(s["label"], s["voxel_count"]) for s in doc["structures"]] == [
        (3, 32),
        (4_000_000_000, 1),
    ]
    np.testing.assert_allclose(
        doc["structures"][0]["bbox_world"], [[0.013, 0.054, 0.104], [0.0145, 0.057, 0.106]]
    )
    assert doc["space"] == "unknown" and doc["units"] == "mm"


def test_bad_input_ends_in_one_line_and_exit_1(tmp_path, capsys):
    nib = pytest.importorskip("nibabel")
    t1 = tmp_path / "t1.nii.gz"
    nib.save(nib.Nifti1Image(fields.intensity_image(n=48), np.eye(4)), str(t1))
    empty = tmp_path / "empty"
    empty.mkdir()
    zero = tmp_path / "zero.nii.gz"
    nib.save(nib.Nifti1Image(np.zeros((3, 3, 3), np.uint8), np.eye(4)), str(zero))
    cases = [
        (tmp_path / "nope.mha", f"{tmp_path / 'nope.mha'}: no such file"),
        (empty, f"{empty} is a folder, not a label field file ("),
        (t1, f"{t1}: this looks like an intensity image (MRI/CT), not a label field: "),
        (zero, f"{zero}: every voxel is background (0): no labels to convert"),
    ]
    for path, start in cases:
        for extra in ((), ("--json",)):
            code, out, err = run(capsys, "info", str(path), *extra)
            assert (code, out) == (1, ""), err
            assert len(err.splitlines()) == 1
            assert err.startswith(f"label-volumes: error: {start}"), err


def test_options_for_label_fields_are_refused_with_a_converted_folder(tmp_path, capsys):
    convert(SAMPLE_LABELS, tmp_path / "atlas")
    code, out, err = run(capsys, "info", str(tmp_path / "atlas"), "--colors", COLORS)
    assert (code, out) == (2, "")
    assert err.splitlines() == [
        "label-volumes: error: --colors, --level and --voxel-size are for label fields: "
        f"{tmp_path / 'atlas'} is a converted folder (its names and level were chosen when it "
        "was converted)"
    ]


def test_atlas_info_is_the_api_of_the_command():
    info = atlas_info(SAMPLE_LABELS)
    assert info.format == "MetaImage" and not info.converted
    assert [s.label for s in info.manifest.structures][:3] == [2, 3, 5]
    assert info.manifest.structure(2).name == "label_2"  # no table: convert's own names


def test_info_never_imports_bpy_nor_openvdb(tmp_path):
    code = (
        "import sys\n"
        "from label_volumes.cli import main\n"
        f"assert main(['info', {SAMPLE!r}, '--json']) == 0\n"
        "loaded = [m for m in ('bpy', 'openvdb', 'pyopenvdb') if m in sys.modules]\n"
        "print(loaded, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == "[]"
    assert json.loads(done.stdout)["structures"][0]["label"] == 2

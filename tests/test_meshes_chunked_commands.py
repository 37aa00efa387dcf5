"""The commands and the add-on on chunked label fields (OME-Zarr label images, BrainGlobe
version 3 atlases): ``mesh`` at either level, ``convert --meshes``, ``render --look surface``
and the add-on's surfaces give the surfaces test_meshes_chunked.py checks against the truth
(its fixtures and checks, shared).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
import test_meshes_chunked as chunked
from test_meshes_chunked import _omezarr, by_label, check_meshes, check_surface, write_bg_v3

from label_volumes.convert.mesh.files import read_mesh_file

from helpers import SAMPLE, read_rgb_levels, run

cells = chunked.cells  # the fixtures, shared
brainglobe = chunked.brainglobe


def test_mesh_command_on_an_omezarr_label_image_at_either_level(cells, tmp_path, capsys):
    out = tmp_path / "c.glb"
    code, stdout, err = run(capsys, "mesh", str(cells.path), "-o", str(out), "--level", "0")
    assert code == 0, err
    assert stdout.startswith("wrote 4 meshes, ")
    lines = err.splitlines()
    assert lines[0].startswith("cells: pyramid level 0 of 2 (34x26x20 voxels of ")
    assert "meshes: surface nets, slab 3 of 3" in lines
    check_meshes(by_label(read_mesh_file(out), cells), cells.truth[0])
    coarse = tmp_path / "coarse"
    code, stdout, err = run(capsys, "mesh", str(cells.path), "-o", str(coarse), "--format",
                            "ply", "--voxel-size", "0.004")  # fmt: skip
    assert code == 0, err
    assert err.splitlines()[0].startswith("cells: pyramid level 1 of 2 (17x13x10 voxels of ")
    meshes = {int(p.name.split("_")[0]): read_mesh_file(p)[p.stem] for p in coarse.iterdir()}
    truth = cells.truth[1]
    assert sorted(meshes) == sorted(truth)
    boxes = np.array([[t.box[0] for t in truth.values()], [t.box[1] for t in truth.values()]])
    field_box = np.array([boxes[0].min(0), boxes[1].max(0)])
    for label, m in meshes.items():  # a few hundred voxels each: closed and placed
        check_surface(m.vertices, m.triangles, truth[label], field_box, label)


def test_mesh_command_on_a_brainglobe_v3_atlas(brainglobe, tmp_path, capsys):
    out = tmp_path / "bg.glb"
    code, stdout, err = run(capsys, "mesh", str(brainglobe.path), "-o", str(out))
    assert code == 0, err
    assert stdout.startswith("wrote 4 meshes, ")
    check_meshes(by_label(read_mesh_file(out), brainglobe), brainglobe.truth[0])
    # labels found while meshing (one read): those asked for and absent are named, as in memory
    some = tmp_path / "some.glb"
    code, stdout, err = run(capsys, "mesh", str(brainglobe.path), "-o", str(some), "--labels",
                            "985,12345")  # fmt: skip
    assert code == 0, err
    assert stdout.startswith("wrote 1 meshes, ")
    assert "warning: 1 labels asked for do not occur in the volume: 12345" in err.splitlines()
    assert list(read_mesh_file(some)) == ["Primary motor area"]
    none = tmp_path / "none.glb"
    code, _, err = run(capsys, "mesh", str(brainglobe.path), "-o", str(none), "--labels", "12345")
    assert code == 1
    assert err.splitlines()[-1] == (
        "label-volumes: error: none of the labels asked for with --labels occur in the volume"
    )
    assert not none.exists()


def test_mesh_level_options_are_convert_s(tmp_path, capsys):
    """--level and --voxel-size: one declaration for both commands, the reader's checks."""
    from label_volumes.cli import build_parser

    parser = build_parser()
    helps = [
        {a.dest: a.help for a in parser.commands[c]._actions if a.dest in ("level", "voxel_size")}
        for c in ("convert", "mesh")
    ]
    assert helps[0] == helps[1] and len(helps[0]) == 2
    code, _, err = run(capsys, "mesh", SAMPLE, "-o", str(tmp_path / "m.glb"), "--level", "1")
    assert code == 2
    assert err.strip().splitlines() == [
        f"label-volumes: error: --level and --voxel-size choose an OME-Zarr pyramid level; "
        f"{SAMPLE} is MetaImage"
    ]
    code, _, err = run(capsys, "mesh", SAMPLE, "-o", str(tmp_path / "m.glb"), "--level", "1",
                       "--voxel-size", "1")  # fmt: skip
    assert code == 2 and "not allowed with argument" in err
    assert not (tmp_path / "m.glb").exists()


def test_convert_with_meshes_on_chunked_inputs(cells, brainglobe, tmp_path, capsys):
    code, _, err = run(capsys, "convert", str(cells.path), "-o", str(tmp_path / "c"),
                       "--meshes", "--level", "0")  # fmt: skip
    assert code == 0, err
    data = json.loads((tmp_path / "c" / "atlas.json").read_text())
    glb = read_mesh_file(tmp_path / "c" / "meshes" / "atlas.glb")
    for s in data["structures"]:
        assert s["mesh_file"] == "meshes/atlas.glb"
        assert s["triangle_count"] == glb[s["name"]].triangle_count > 0
    check_meshes(by_label(glb, cells), cells.truth[0])
    code, _, err = run(capsys, "convert", str(brainglobe.path), "-o", str(tmp_path / "b"),
                       "--meshes", "ply")  # fmt: skip
    assert code == 0, err
    data = json.loads((tmp_path / "b" / "atlas.json").read_text())
    meshes = {s["label"]: read_mesh_file(tmp_path / "b" / s["mesh_file"]) for s in
              data["structures"]}  # fmt: skip
    check_meshes({k: next(iter(v.values())) for k, v in meshes.items()}, brainglobe.truth[0])


# --------------------------------------------------------------------------- Blender


@pytest.mark.render
@pytest.mark.parametrize("which", ["omezarr", "brainglobe"])
def test_render_look_surface_on_chunked_inputs(which, tmp_path, monkeypatch, capsys):
    pytest.importorskip("bpy")
    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    source = _omezarr(tmp_path, "ngff05") if which == "omezarr" else write_bg_v3(tmp_path / "bg")
    png = tmp_path / "s.png"
    code, _, err = run(capsys, "render", str(source.path), "-o", str(png), "--size", "64", "64",
                       "--preset", "draft", "--look", "surface")  # fmt: skip
    assert code == 0, err
    assert any(line.startswith("making meshes of 4 structures") for line in err.splitlines())
    coloured = int((np.abs(read_rgb_levels(png) - 255).max(-1) > 8).sum())
    assert coloured > 200, coloured  # the surfaces on white


def _surface_arrays(obj) -> tuple[np.ndarray, np.ndarray]:
    mesh = obj.data
    v = np.zeros(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", v)
    t = np.zeros(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", t)
    assert all(len(p.vertices) == 3 for p in mesh.polygons)
    return v.reshape(-1, 3), t.reshape(-1, 3)


def test_addon_surfaces_of_chunked_atlases(blender, tmp_path, monkeypatch):
    """ensure_surfaces on a BrainGlobe v3 atlas (through the cache) and on an OME-Zarr atlas
    converted at its coarser level: meshes made from the level the atlas was converted from."""
    from label_volumes import api
    from label_volumes.addon.scene import atlas, surfaces

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    bg = write_bg_v3(tmp_path / "bg")
    loaded = atlas.load(bg.path)
    made = surfaces.ensure_surfaces(loaded.root, labels=list(loaded.structures))
    assert len(made) == 4
    arrays = {int(o["lv_label"]): _surface_arrays(o) for o in made}
    check_meshes({k: _Mesh(*v) for k, v in arrays.items()}, bg.truth[0])

    cells = _omezarr(tmp_path / "z", "ngff05")
    api.convert(cells.path, tmp_path / "coarse", level=1)
    reference = tmp_path / "ref.glb"
    api.mesh(cells.path, reference, level=1)
    want = {label: read_mesh_file(reference)[name].triangle_count
            for label, name in cells.names.items()}  # fmt: skip
    loaded = atlas.load_atlas(tmp_path / "coarse")
    made = surfaces.ensure_surfaces(loaded.root, labels=list(loaded.structures))
    assert {int(o["lv_label"]): len(o.data.polygons) for o in made} == want


@dataclass
class _Mesh:
    vertices: np.ndarray
    triangles: np.ndarray

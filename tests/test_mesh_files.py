"""Mesh files and the mesh command: every format reads back as written, the .glb's own
accessors and Blender's glTF importer agree with our meshes, the manifest records them, and bad
input or options fail cleanly.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from label_volumes.convert.labelfield import present_labels
from label_volumes.convert.mesh.export import MeshOptions, make_meshes, write_meshes
from label_volumes.convert.mesh.extract import extract_meshes
from label_volumes.convert.mesh.files import read_mesh_file
from label_volumes.convert.readers import read_label_field

from helpers import SAMPLE_COLORS as COLORS
from helpers import SAMPLE_LABELS as SAMPLE
from helpers import run


@pytest.mark.parametrize("fmt", ["ply", "stl", "obj", "glb"])
def test_every_format_reads_back_as_written(tmp_path, fmt):
    field = read_label_field(SAMPLE).right_handed()
    rows = [(40, "left_caudate_nucleus", (0.9, 0.3, 0.25)), (300, "corpus_callosum", (1, 1, 0))]
    meshes = extract_meshes(field, [40, 300])
    written = write_meshes(field, rows, tmp_path, MeshOptions(fmt))
    for label, name, _ in rows:
        back = read_mesh_file(tmp_path / written[label].file)
        mesh = back[name] if fmt == "glb" else next(iter(back.values()))
        assert mesh.triangle_count == written[label].triangle_count == meshes[label].triangle_count
        np.testing.assert_allclose(
            np.sort(mesh.vertices, axis=0), np.sort(meshes[label].vertices, axis=0), atol=2e-4
        )
    if fmt == "ply":
        header = (tmp_path / written[40].file).read_bytes()[:400]
        assert b"property uchar red" in header and b"format binary_little_endian" in header


def test_glb_normals_point_outward_along_the_triangles(tmp_path):
    """The .glb's NORMAL accessor, read from the file itself, against normals computed here
    from its own positions and triangles (area-weighted sums): the same direction, outward.
    The POSITION bounds it declares are exactly those of its data."""
    import struct

    out = tmp_path / "atlas.glb"
    make_meshes(SAMPLE, out, colors=COLORS)
    data = out.read_bytes()
    (jlen,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + jlen])
    blob = data[28 + jlen :]

    def accessor(index: int, dtype, width: int) -> np.ndarray:
        acc = doc["accessors"][index]
        view = doc["bufferViews"][acc["bufferView"]]
        size = acc["count"] * {"VEC3": 3, "SCALAR": 1}[acc["type"]]
        flat = np.frombuffer(blob, dtype, size, view["byteOffset"])
        return flat.reshape(-1, width).astype(np.float64 if dtype == np.float32 else np.int64)

    assert len(doc["meshes"]) == 12
    for gl_mesh in doc["meshes"]:
        prim = gl_mesh["primitives"][0]
        pos = accessor(prim["attributes"]["POSITION"], np.float32, 3)
        nor = accessor(prim["attributes"]["NORMAL"], np.float32, 3)
        tri = accessor(prim["indices"], np.uint32, 3)
        declared = doc["accessors"][prim["attributes"]["POSITION"]]
        assert declared["min"] == pos.min(axis=0).tolist()  # exact, as validators demand
        assert declared["max"] == pos.max(axis=0).tolist()
        face = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
        expect = np.zeros_like(pos)
        for k in range(3):
            np.add.at(expect, tri[:, k], face)
        expect /= np.linalg.norm(expect, axis=1, keepdims=True)
        np.testing.assert_allclose(np.linalg.norm(nor, axis=1), 1.0, atol=1e-5)
        cos = (nor * expect).sum(axis=1)
        assert cos.min() > 0.5, gl_mesh["name"]  # never pointing inward
        # quads weigh their corners a little differently from triangles: small structures
        # differ most (measured: 96 % of the pineal gland's vertices within 18 degrees)
        assert np.mean(cos > 0.9) > 0.98 and cos.mean() > 0.99, gl_mesh["name"]


def test_convert_with_meshes_records_them_in_the_manifest(tmp_path, capsys):
    code, _, err = run(
        capsys, "convert", str(SAMPLE), "--colors", str(COLORS), "-o", str(tmp_path / "a"),
        "--meshes",
    )  # fmt: skip
    assert code == 0, err
    data = json.loads((tmp_path / "a" / "atlas.json").read_text())
    assert data["mesh_format"] == "glb" and data["mesh_smoothing"] == 25
    glb = read_mesh_file(tmp_path / "a" / "meshes" / "atlas.glb")
    for s in data["structures"]:
        assert s["mesh_file"] == "meshes/atlas.glb"
        assert s["triangle_count"] == glb[s["name"]].triangle_count > 0


def test_mesh_command_writes_one_glb(tmp_path, capsys):
    out = tmp_path / "brain.glb"
    code, stdout, err = run(capsys, "mesh", str(SAMPLE), "--colors", str(COLORS), "-o", str(out))
    assert code == 0, err
    assert stdout.startswith("wrote 12 meshes, ")
    assert len(read_mesh_file(out)) == 12
    umask = os.umask(0)
    os.umask(umask)
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~umask)  # an ordinary file, not 0600
    assert [p.name for p in tmp_path.iterdir()] == ["brain.glb"]  # no partial file left


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--mesh-smoothing", "-1"], "--mesh-smoothing must be an iteration count from 0 to 200, "
         "got -1"),
        (["--decimate", "0"], "--decimate is the fraction of triangles to keep, in (0, 1], "
         "got 0.0"),
        (["--decimate", "1.5"], "--decimate is the fraction of triangles to keep, in (0, 1], "
         "got 1.5"),
    ],
)  # fmt: skip
def test_bad_mesh_options_exit_2(tmp_path, capsys, args, message):
    code, _, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "m"), *args)
    assert code == 2
    assert err.strip().splitlines() == [f"label-volumes: error: {message}"]
    assert not (tmp_path / "m").exists()


def test_glb_imports_in_blender_where_the_volumes_are(tmp_path, blender):
    """Blender's own glTF importer: one object per structure, named, coloured, in place."""
    import addon_utils

    from label_volumes.convert.colors import srgb_to_linear

    field = read_label_field(SAMPLE).right_handed()
    meshes = extract_meshes(field, present_labels(field.labels))

    out = tmp_path / "atlas.glb"
    result = make_meshes(SAMPLE, out, colors=COLORS)
    assert result.structures == 12
    addon_utils.enable("io_scene_gltf2", default_set=False)
    assert blender.ops.import_scene.gltf(filepath=str(out)) == {"FINISHED"}
    table = {int(r.split(",")[0]): r.split(",") for r in COLORS.read_text().splitlines()[1:]}
    objects = {o.name: o for o in blender.data.objects if o.type == "MESH"}
    assert len(objects) == 12
    for label, row in table.items():
        obj = objects[row[1]]
        world = np.array([obj.matrix_world @ v.co for v in obj.data.vertices]) * 1000.0
        ours = meshes[label].vertices
        assert len(world) == len(ours)
        np.testing.assert_allclose(np.sort(world, axis=0), np.sort(ours, axis=0), atol=0.1)
        base = obj.data.materials[0].node_tree.nodes["Principled BSDF"].inputs["Base Color"]
        want = [srgb_to_linear(int(c) / 255) for c in row[2:5]]
        np.testing.assert_allclose(list(base.default_value)[:3], want, atol=1e-3)


def test_mesh_refuses_an_intensity_image_and_a_single_ply(tmp_path, capsys):
    """mesh ran 46 s on a T1 given by mistake and wrote 1.5 GB; -o x.ply made a folder."""
    import nibabel as nib

    import fields

    t1 = tmp_path / "t1.nii.gz"
    nib.save(nib.Nifti1Image(fields.intensity_image(n=48), np.eye(4)), str(t1))
    code, _, err = run(capsys, "mesh", str(t1), "-o", str(tmp_path / "t1.glb"))
    assert code == 1
    (line,) = err.strip().splitlines()
    assert line.startswith(f"label-volumes: error: {t1}: this looks like an intensity image")
    assert list(tmp_path.iterdir()) == [t1]
    small = tmp_path / "ct.nii"
    nib.save(nib.Nifti1Image(fields.intensity_image(n=16, dtype=np.uint8), np.eye(4)), str(small))
    code, out, err = run(capsys, "mesh", str(small), "-o", str(tmp_path / "ct.glb"),
                         "--treat-as-labels", "--mesh-smoothing", "0")  # fmt: skip
    assert code == 0, err
    assert out.startswith("wrote ") and (tmp_path / "ct.glb").is_file()
    code, _, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "x.ply"))
    assert code == 2
    assert err.strip().splitlines() == [
        f"label-volumes: error: -o {tmp_path / 'x.ply'}: .ply meshes are one file per structure: "
        "give a folder (with --format ply), or a .glb file for all of them in one"
    ]
    assert not (tmp_path / "x.ply").exists()


def test_mesh_never_replaces_a_folder_holding_its_input_and_warns_of_absent_labels(
    tmp_path, capsys
):
    """mesh shares convert's checks: `-o . --force` beside the label field would delete it."""
    work = tmp_path / "work"
    work.mkdir()
    field = work / "labels.mha"
    field.write_bytes(SAMPLE.read_bytes())
    code, _, err = run(capsys, "mesh", str(field), "-o", str(work), "--force")
    assert code == 2
    assert err.strip().splitlines() == [
        f"label-volumes: error: -o {work}: the output folder holds the label field {field}, "
        "which replacing it would delete; choose another output folder"
    ]
    assert sorted(p.name for p in work.iterdir()) == ["labels.mha"]
    code, out, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "m.glb"),
                         "--labels", "40,41,999")  # fmt: skip
    assert code == 0, err
    assert out.startswith("wrote 2 meshes, ")
    assert "warning: 1 labels asked for do not occur in the volume: 999" in err.splitlines()

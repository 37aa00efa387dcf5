"""Surface meshes: closed, welded to their neighbours, placed, sized and smooth, in every format.

Every check is independent arithmetic on the mesh arrays and on the label field's geometry as
the sample's generator defines it (not VTK's). The sample is stored mirrored, so orientation
and placement are checked through the right-handed conversion too.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from label_volumes.convert.labelfield import present_labels
from label_volumes.convert.mesh_export import MeshOptions, make_meshes, write_meshes
from label_volumes.convert.mesh_io import read_mesh_file
from label_volumes.convert.meshes import extract_meshes
from label_volumes.convert.readers import read_label_field

from helpers import SAMPLE_COLORS as COLORS
from helpers import SAMPLE_LABELS as SAMPLE
from helpers import load_sample_truth, run, truth_world


@pytest.fixture(scope="module")
def truth():
    """The sample's labels as stored and its geometry, from the generator."""
    return load_sample_truth()


@pytest.fixture(scope="module")
def meshes():
    field = read_label_field(SAMPLE).right_handed()
    return extract_meshes(field, present_labels(field.labels))


def _enclosed_volume(mesh) -> float:
    v = mesh.vertices.astype(np.float64)
    t = mesh.triangles
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6)


def _edge_uses(mesh) -> np.ndarray:
    """How many triangles use each edge, with vertices welded by position."""
    _, weld = np.unique(mesh.vertices, axis=0, return_inverse=True)
    t = weld.reshape(-1)[mesh.triangles]
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]


def _mean_neighbour_angle(mesh) -> float:
    """Mean angle (degrees) between the normals of triangles that share an edge."""
    v, t = mesh.vertices.astype(np.float64), mesh.triangles.astype(np.int64)
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    face = np.tile(np.arange(len(t)), 3)
    key = edges[:, 0] * len(v) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    key, face = key[order], face[order]
    same = key[1:] == key[:-1]
    cos = np.clip((n[face[:-1][same]] * n[face[1:][same]]).sum(1), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).mean())


def _voxel_faces(labels: np.ndarray) -> dict[tuple[int, int], int]:
    """How many faces neighbouring voxels of two different labels share, by (smaller, larger)
    label: surface nets make one quad, two triangles, of each."""
    pairs = []
    for axis in range(3):
        x = np.moveaxis(labels, axis, 0)
        lo, hi = x[:-1].ravel(), x[1:].ravel()
        differ = lo != hi
        pairs.append(np.stack([np.minimum(lo, hi)[differ], np.maximum(lo, hi)[differ]], axis=1))
    found, counts = np.unique(np.concatenate(pairs), axis=0, return_counts=True)
    return {(int(a), int(b)): int(n) for (a, b), n in zip(found, counts, strict=True)}


def test_every_structure_mesh_is_closed_and_faces_outward(meshes, truth):
    labels, _ = truth
    assert sorted(meshes) == sorted(int(v) for v in np.unique(labels) if v)
    for label, mesh in meshes.items():
        uses = _edge_uses(mesh)
        assert uses.min() == uses.max() == 2, label  # no structure reaches the field's border
        assert _enclosed_volume(mesh) > 0, label  # outward normals, though the file mirrors


@pytest.fixture(scope="module")
def voxel_step_meshes():
    """Unsmoothed: every quad a square, both diagonals equally long (the split's tie rule)."""
    field = read_label_field(SAMPLE).right_handed()
    return extract_meshes(field, present_labels(field.labels), smoothing=0)


@pytest.mark.parametrize("which", ["meshes", "voxel_step_meshes"])
def test_neighbours_share_their_boundary_exactly(which, request, truth):
    """Across all meshes, each triangle occurs once (against the background) or twice, in
    opposite windings (a boundary two structures share): no gaps and no overlaps, smoothed or
    not (both structures split a shared quad along the same diagonal); the counts follow from
    the label field alone (:func:`_voxel_faces`)."""
    meshes = request.getfixturevalue(which)
    faces = _voxel_faces(truth[0])
    against_background = sum(n for (a, _), n in faces.items() if a == 0)
    between_structures = sum(n for (a, _), n in faces.items() if a != 0)
    seen: dict[bytes, list[tuple[int, tuple]]] = {}
    for label, mesh in meshes.items():
        corners = mesh.vertices[mesh.triangles]  # (M, 3, 3)
        for tri in corners:
            keys = [c.tobytes() for c in tri]
            start = keys.index(min(keys))
            cyclic = tuple(keys[start:] + keys[:start])
            seen.setdefault(b"".join(sorted(keys)), []).append((label, cyclic))
    shared = 0
    for uses in seen.values():
        assert len(uses) in (1, 2)
        if len(uses) == 2:
            (a, wa), (b, wb) = uses
            assert a != b
            assert wa == (wb[0], wb[2], wb[1])  # the same triangle, wound the other way
            shared += 1
    assert shared == 2 * between_structures > 5000  # hemispheres, white matter, ventricles...
    assert len(seen) - shared == 2 * against_background


def _odd_labels_field():
    """Axis-aligned, isotropic 1 mm voxels (every unsmoothed quad a square: all ties), labels
    below zero and above 2**24 (the sorted lookup, not the table), and a structure of two
    specks far apart (renumbered by sorting, not by marking)."""
    from label_volumes.convert.labelfield import LabelField

    a = np.zeros((40, 36, 30), np.int64)
    a[4:20, 5:30, 3:25] = -5
    a[20:34, 5:30, 3:25] = 1 << 30
    a[12:26, 12:22, 10:18] = 7  # inside both, touching each
    a[1:3, 1:3, 1:3] = 99
    a[37:39, 33:35, 27:29] = 99
    return LabelField(a, (1.0, 1.0, 1.0), (-20.0, 5.0, 2.0), np.eye(3))


def test_odd_labels_and_many_threads_give_closed_shared_exact_meshes(monkeypatch):
    """Unsmoothed surface nets are exact: each structure's mesh encloses its voxels' volume;
    neighbours share every triangle of their boundary; and the big-structure path on worker
    threads gives the very arrays the calling thread gives."""
    from label_volumes.convert import mesh_split

    field = _odd_labels_field()
    labels = [-5, 7, 99, 1 << 30]
    monkeypatch.setattr(mesh_split, "SMALL_FACES", 10**9)  # all in the calling thread
    alone = extract_meshes(field, labels, smoothing=0)
    monkeypatch.setattr(mesh_split, "SMALL_FACES", 0)  # all on the worker threads
    threaded = extract_meshes(field, labels, smoothing=0)
    assert sorted(alone) == sorted(threaded) == sorted(labels)
    for label in labels:
        mesh = alone[label]
        for part in ("vertices", "triangles", "normals"):
            np.testing.assert_array_equal(getattr(threaded[label], part), getattr(mesh, part))
        uses = _edge_uses(mesh)
        assert uses.min() == 2 and set(np.unique(uses)) <= {2, 4}, label  # closed
        count = int((field.labels == label).sum())
        assert _enclosed_volume(mesh) == pytest.approx(count, rel=1e-5), label
    assert len(np.unique(alone[99].vertices, axis=0)) == 2 * 26  # two specks: 3 x 3 x 3 - 1
    # -5 | 7 and 7 | 2**30 share whole walls: every one of their triangles, turned around
    faces = _voxel_faces(field.labels)
    for a, b in ((-5, 7), (7, 1 << 30), (-5, 1 << 30)):
        ta = {frozenset(map(bytes, t)) for t in alone[a].vertices[alone[a].triangles]}
        tb = {frozenset(map(bytes, t)) for t in alone[b].vertices[alone[b].triangles]}
        assert len(ta & tb) == 2 * faces[(a, b)] > 0, (a, b)


def test_vertices_lie_within_a_voxel_diagonal_of_their_boundary_voxels(meshes, truth):
    """Each vertex, in world mm, is within one voxel diagonal of a voxel of its structure that
    touches another label (the voxels within 3 index steps of the vertex are searched: more
    than a diagonal on every axis)."""
    labels, geometry = truth
    d, sp, o = (np.asarray(geometry[k], float) for k in ("direction", "spacing", "origin"))
    to_index = np.linalg.inv(d @ np.diag(sp))
    diagonal = float(np.linalg.norm(sp))
    steps = np.stack(np.meshgrid(*[np.arange(-3, 4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    shape = np.array(labels.shape)
    for label, mesh in meshes.items():
        inside = np.pad(labels == label, 1)
        interior = inside.copy()
        for axis in range(3):
            for step in (-1, 1):
                interior &= np.roll(inside, step, axis)
        boundary = inside & ~interior  # padded by one voxel on each side
        ijk = np.rint((mesh.vertices.astype(np.float64) - o) @ to_index.T).astype(int)
        cand = ijk[:, None, :] + steps[None, :, :]  # (N, 343, 3) file indices
        ok = np.all((cand >= -1) & (cand <= shape), axis=-1)
        safe = np.clip(cand + 1, 0, shape + 1)
        hit = boundary[safe[..., 0], safe[..., 1], safe[..., 2]] & ok
        dist = np.linalg.norm(
            truth_world(geometry, cand.reshape(-1, 3)).reshape(cand.shape)
            - mesh.vertices[:, None, :],
            axis=-1,
        )
        nearest = np.where(hit, dist, np.inf).min(axis=1)
        assert nearest.max() <= diagonal, (label, float(nearest.max()), diagonal)


def test_enclosed_volume_matches_the_voxel_count(meshes, truth):
    labels, geometry = truth
    voxel = float(np.prod(geometry["spacing"]))
    checked = 0
    for label, mesh in meshes.items():
        count = int((labels == label).sum())
        if count >= 1000:
            ratio = _enclosed_volume(mesh) / (count * voxel)
            assert abs(ratio - 1) <= 0.05, (label, ratio)
            checked += 1
    assert checked == 9


def test_default_smoothing_removes_the_voxel_steps():
    field = read_label_field(SAMPLE).right_handed()
    labels = present_labels(field.labels)
    steps = extract_meshes(field, labels, smoothing=0)
    smooth = extract_meshes(field, labels)
    raw = np.mean([_mean_neighbour_angle(m) for m in steps.values()])
    done = np.mean([_mean_neighbour_angle(m) for m in smooth.values()])
    print(f"mean angle between neighbouring triangles: unsmoothed {raw:.1f}, default {done:.1f}")
    assert raw > 15.0
    assert done <= 12.0
    # unsmoothed surface nets are exact: the enclosed volume is the voxel volume
    voxel = float(np.prod(field.spacing))
    for label, mesh in steps.items():
        count = int((field.labels == label).sum())
        assert _enclosed_volume(mesh) == pytest.approx(count * voxel, rel=1e-4)


def test_mirrored_and_right_handed_files_give_the_same_surfaces(tmp_path, truth):
    """The same world content stored with the opposite handedness: the same triangles."""
    import nibabel as nib

    labels, geometry = truth
    m = np.eye(4)
    m[:3, :3] = np.asarray(geometry["direction"]) @ np.diag(geometry["spacing"])
    m[:3, 3] = geometry["origin"]
    flip = np.eye(4)
    flip[2, 2], flip[2, 3] = -1.0, labels.shape[2] - 1
    mirrored, twin = tmp_path / "a.nii.gz", tmp_path / "b.nii.gz"
    nib.save(nib.Nifti1Image(labels, m), str(mirrored))
    nib.save(nib.Nifti1Image(np.ascontiguousarray(labels[:, :, ::-1]), m @ flip), str(twin))
    a, b = (read_label_field(p).right_handed() for p in (mirrored, twin))
    assert np.linalg.det(m[:3, :3]) < 0 < np.linalg.det((m @ flip)[:3, :3])
    ma, mb = (extract_meshes(f, [13], smoothing=0)[13] for f in (a, b))
    assert ma.triangle_count == mb.triangle_count
    np.testing.assert_allclose(
        np.sort(ma.vertices, axis=0), np.sort(mb.vertices, axis=0), atol=1e-3
    )
    assert _enclosed_volume(ma) == pytest.approx(_enclosed_volume(mb), rel=1e-5)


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


def test_decimation_keeps_meshes_closed_and_welded():
    field = read_label_field(SAMPLE).right_handed()
    labels = present_labels(field.labels)
    full = extract_meshes(field, labels)
    half = extract_meshes(field, labels, decimate=0.5)
    ratio = sum(m.triangle_count for m in half.values()) / sum(
        m.triangle_count for m in full.values()
    )
    assert 0.35 <= ratio <= 0.65
    for label, mesh in half.items():
        uses = _edge_uses(mesh)
        assert uses.min() == uses.max() == 2, label
        full_volume = _enclosed_volume(full[label])
        assert _enclosed_volume(mesh) == pytest.approx(full_volume, rel=0.05), label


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
    assert oct(out.stat().st_mode & 0o777) != oct(0o600)
    assert [p.name for p in tmp_path.iterdir()] == ["brain.glb"]  # no partial file left


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--mesh-smoothing", "-1"], "--mesh-smoothing must be an iteration count"),
        (["--decimate", "0"], "--decimate is the fraction of triangles to keep"),
        (["--decimate", "1.5"], "--decimate is the fraction of triangles to keep"),
    ],
)
def test_bad_mesh_options_exit_2(tmp_path, capsys, args, message):
    code, _, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "m"), *args)
    assert code == 2
    assert message in err.strip().splitlines()[-1]
    assert not (tmp_path / "m").exists()


def test_glb_imports_in_blender_where_the_volumes_are(tmp_path, blender, meshes):
    """Blender's own glTF importer: one object per structure, named, coloured, in place."""
    import addon_utils

    from label_volumes.convert.colors import srgb_to_linear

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
    assert f"{t1}: this looks like an intensity image" in err
    assert list(tmp_path.iterdir()) == [t1]
    small = tmp_path / "ct.nii"
    nib.save(nib.Nifti1Image(fields.intensity_image(n=16, dtype=np.uint8), np.eye(4)), str(small))
    code, out, err = run(capsys, "mesh", str(small), "-o", str(tmp_path / "ct.glb"),
                         "--treat-as-labels", "--mesh-smoothing", "0")  # fmt: skip
    assert code == 0, err
    assert out.startswith("wrote ") and (tmp_path / "ct.glb").is_file()
    code, _, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "x.ply"))
    assert code == 2
    assert "-o " in err and ".ply meshes are one file per structure: give a folder" in err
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
    assert "the output folder holds the label field" in err
    assert sorted(p.name for p in work.iterdir()) == ["labels.mha"]
    code, out, err = run(capsys, "mesh", str(SAMPLE), "-o", str(tmp_path / "m.glb"),
                         "--labels", "40,41,999")  # fmt: skip
    assert code == 0, err
    assert out.startswith("wrote 2 meshes, ")
    assert "warning: 1 labels asked for do not occur in the volume: 999" in err


def test_vtk_runs_on_every_core_unless_the_user_chose(monkeypatch):
    from vtkmodules.vtkCommonCore import vtkSMPTools

    from label_volumes.convert.surface_nets import use_all_cores

    before = vtkSMPTools.GetBackend()
    try:
        vtkSMPTools.SetBackend("Sequential")
        monkeypatch.setenv("VTK_SMP_BACKEND_IN_USE", "Sequential")
        use_all_cores()
        assert vtkSMPTools.GetBackend() == "Sequential"
        monkeypatch.delenv("VTK_SMP_BACKEND_IN_USE")
        use_all_cores()
        assert vtkSMPTools.GetBackend() == "STDThread"
    finally:
        vtkSMPTools.SetBackend(before)

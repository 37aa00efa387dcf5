"""Surface meshes: closed, welded to their neighbours, placed, sized and smooth (the files
they are written to: test_mesh_files.py).

Every check is independent arithmetic on the mesh arrays and on the label field's geometry as
the sample's generator defines it (not VTK's). The sample is stored mirrored, so orientation
and placement are checked through the right-handed conversion too.
"""

from __future__ import annotations

import numpy as np
import pytest

from label_volumes.convert.labelfield import present_labels
from label_volumes.convert.mesh.extract import extract_meshes
from label_volumes.convert.readers import read_label_field

from helpers import SAMPLE_LABELS as SAMPLE
from helpers import load_sample_truth, truth_world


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
    from label_volumes.convert.mesh import split as mesh_split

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


def test_vtk_runs_on_every_core_unless_the_user_chose(monkeypatch):
    from vtkmodules.vtkCommonCore import vtkSMPTools

    from label_volumes.convert.mesh.surface_nets import use_all_cores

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

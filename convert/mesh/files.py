"""Mesh files: glTF binary (one file, a named node per structure), PLY, STL and OBJ.

Every format is written by numpy alone, so other tools read our meshes without us:

* ``glb``: glTF 2.0 binary, metres and glTF's axes (+Y up): atlas mm (x, y, z) are stored as
  (x, z, -y) / 1000, so that Blender's glTF importer (which turns +Y up into +Z up) puts each
  structure exactly where our volumes are. One node and mesh per structure, named after it, with
  a material of its colour (``baseColorFactor``, linear) and its label in ``extras``.
* ``ply``: binary little-endian, one file per structure, world mm, vertex colours (sRGB 0..255).
* ``stl``: binary, one file per structure, world mm (facet normals from the winding).
* ``obj``: text, one file per structure, world mm, with a ``.mtl`` holding its colour.

:func:`read_mesh_file` reads our own files of every format back into :class:`~.meshes.Mesh`
objects in world mm (the add-on loads meshes this way, with no importer involved).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from ..colors import srgb_to_linear
from ..errors import InputError
from .extract import Mesh

FORMATS = ("glb", "ply", "stl", "obj")
DEFAULT_FORMAT = "glb"
MESHES_DIR = "meshes"
COMBINED_GLB = "atlas.glb"
MM_TO_M = 0.001
_GLB_MAGIC, _JSON, _BIN = 0x46546C67, 0x4E4F534A, 0x004E4942

# atlas mm (x, y, z) -> glTF metres (x, z, -y): a rotation (det +1), so winding is kept
_TO_GLTF = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]) * MM_TO_M


def write_glb(path: Path, meshes: list[tuple[int, str, tuple[float, float, float], Mesh]]) -> None:
    """One .glb holding (label, name, sRGB colour, mesh) entries, a node each.

    The layout (sizes and bounds) is known before any array is turned, so each structure's
    positions and normals go onto glTF's axes in one reused buffer as they are written.
    """
    size = 0
    views, accessors, gl_meshes, nodes, materials = [], [], [], [], []

    def add_view(nbytes: int, target: int) -> int:
        nonlocal size
        views.append({"buffer": 0, "byteOffset": size, "byteLength": nbytes, "target": target})
        size += nbytes  # every array here holds 4-byte numbers: the next stays aligned
        return len(views) - 1

    colors = np.array([color for _, _, color, _ in meshes], np.float64).reshape(-1, 3)
    linear_colors = srgb_to_linear(colors).tolist()  # all at once: atlases of 10,000 cells
    for (label, name, _, mesh), linear in zip(meshes, linear_colors, strict=True):
        (lo, hi), count, base = _gltf_bounds(mesh.vertices), len(mesh.vertices), len(accessors)
        accessors += [
            {"bufferView": add_view(12 * count, 34962), "componentType": 5126,
             "count": count, "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": add_view(12 * count, 34962), "componentType": 5126,
             "count": count, "type": "VEC3"},
            {"bufferView": add_view(4 * mesh.triangles.size, 34963), "componentType": 5125,
             "count": int(mesh.triangles.size), "type": "SCALAR"},
        ]  # fmt: skip
        materials.append(
            {"name": name, "pbrMetallicRoughness": {"baseColorFactor": [*linear, 1.0],
             "metallicFactor": 0.0, "roughnessFactor": 0.6}, "doubleSided": False}
        )  # fmt: skip
        gl_meshes.append({"name": name, "primitives": [{
            "attributes": {"POSITION": base, "NORMAL": base + 1}, "indices": base + 2,
            "material": len(materials) - 1, "mode": 4}]})  # fmt: skip
        nodes.append({"name": name, "mesh": len(gl_meshes) - 1, "extras": {"label": label}})
    doc = {
        "asset": {"version": "2.0", "generator": "Label Volumes"},
        "scene": 0,
        "scenes": [{"name": "atlas", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": gl_meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": size}],
    }
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + size
    longest = max((len(mesh.vertices) for _, _, _, mesh in meshes), default=0)
    scratch = np.empty((longest, 3), np.float32)
    with open(path, "wb") as f:
        f.write(struct.pack("<III", _GLB_MAGIC, 2, total))
        f.write(struct.pack("<II", len(text), _JSON) + text)
        f.write(struct.pack("<II", size, _BIN))
        for _, _, _, mesh in meshes:
            f.write(_on_gltf_axes(mesh.vertices, scratch, positions=True))
            f.write(_on_gltf_axes(mesh.vertex_normals(), scratch, positions=False))
            f.write(np.ascontiguousarray(mesh.triangles, np.uint32).reshape(-1).view(np.uint8))


#: For each glTF axis, the atlas axis it comes from and the factor (mm to m, and the sign).
_GLTF_AXES = [(int(np.flatnonzero(row)[0]), float(row[np.flatnonzero(row)[0]])) for row in _TO_GLTF]


def _on_gltf_axes(values: np.ndarray, out: np.ndarray, positions: bool) -> np.ndarray:
    """Positions (mm to metres) or normals (turned only) on glTF's axes, as bytes of ``out``."""
    view = out[: len(values)]
    for k, (source, factor) in enumerate(_GLTF_AXES):
        if positions:  # in float64, as the bounds are: the same float32 values
            view[:, k] = values[:, source].astype(np.float64) * factor
        else:
            view[:, k] = values[:, source] * np.float32(np.sign(factor))
    return view.reshape(-1).view(np.uint8)  # bytes to write (also for an empty mesh)


def _gltf_bounds(vertices: np.ndarray) -> tuple[list[float], list[float]]:
    """The POSITION accessor's min and max: those of the values :func:`_on_gltf_axes` writes
    (each glTF axis is a monotonic map of one atlas axis, so its extremes come from that one)."""
    if not len(vertices):
        return [0.0] * 3, [0.0] * 3
    columns = [vertices[:, k] for k in range(3)]  # ten times faster than min(axis=0) here
    lo = [float(c.min()) for c in columns]
    hi = [float(c.max()) for c in columns]
    ends = [
        sorted((np.float32(lo[source] * factor), np.float32(hi[source] * factor)))
        for source, factor in _GLTF_AXES
    ]
    return [float(a) for a, _ in ends], [float(b) for _, b in ends]


def write_ply(path: Path, mesh: Mesh, color: tuple[float, float, float]) -> None:
    """Binary PLY, world mm, every vertex in the structure's sRGB colour."""
    rgb = np.clip(np.rint(np.asarray(color) * 255), 0, 255).astype(np.uint8)
    vert = np.zeros(len(mesh.vertices), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    vert["p"], vert["c"] = mesh.vertices, rgb
    faces = np.zeros(len(mesh.triangles), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, mesh.triangles
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment Label Volumes, world mm\n"
        f"element vertex {len(vert)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + vert.tobytes() + faces.tobytes())


def write_stl(path: Path, mesh: Mesh, name: str) -> None:
    """Binary STL, world mm."""
    v = mesh.vertices[mesh.triangles]  # (M, 3, 3)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    rec = np.zeros(len(v), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = n, v
    head = f"Label Volumes {name} (mm)".encode("ascii", "replace")[:80].ljust(80, b" ")
    with open(path, "wb") as f:
        f.write(head + struct.pack("<I", len(rec)) + rec.tobytes())


def write_obj(path: Path, mesh: Mesh, name: str, color: tuple[float, float, float]) -> None:
    """Text OBJ in world mm beside a .mtl of the same stem holding the colour."""
    mtl = path.with_suffix(".mtl")
    mtl.write_text(f"newmtl {name}\nKd {color[0]:.6f} {color[1]:.6f} {color[2]:.6f}\n")
    with open(path, "w", encoding="ascii") as f:
        f.write(f"# Label Volumes, world mm\nmtllib {mtl.name}\no {name}\n")
        np.savetxt(f, mesh.vertices, fmt="v %.5f %.5f %.5f")
        f.write(f"usemtl {name}\n")
        np.savetxt(f, mesh.triangles.astype(np.int64) + 1, fmt="f %d %d %d")


def read_mesh_file(path: Path) -> dict[str, Mesh]:
    """Meshes in world mm by name from a file we wrote (.glb: every node; others: one)."""
    path = Path(path)
    try:
        suffix = path.suffix.lower()
        if suffix == ".glb":
            return _read_glb(path)
        reader = {".ply": _read_ply, ".stl": _read_stl, ".obj": _read_obj}.get(suffix)
        if reader is None:
            raise InputError(f"{path}: not a mesh file this version writes")
        return {path.stem: reader(path)}
    except (OSError, ValueError, KeyError, IndexError, struct.error) as exc:
        raise InputError(f"{path}: cannot read the mesh ({exc})") from None


def _read_glb(path: Path) -> dict[str, Mesh]:
    data = path.read_bytes()
    magic, _, _ = struct.unpack_from("<III", data)
    if magic != _GLB_MAGIC:
        raise InputError(f"{path}: not a glTF binary file")
    jlen, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20 : 20 + jlen])
    blen, _ = struct.unpack_from("<II", data, 20 + jlen)
    blob = data[28 + jlen : 28 + jlen + blen]

    def array(index: int) -> np.ndarray:
        acc = doc["accessors"][index]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = {5126: np.float32, 5125: np.uint32}[acc["componentType"]]
        width = 3 if acc["type"] == "VEC3" else 1
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        a = np.frombuffer(blob, dtype, acc["count"] * width, start)
        return a.reshape(-1, width) if width > 1 else a

    back = np.linalg.inv(_TO_GLTF)
    out = {}
    for node in doc["nodes"]:
        prim = doc["meshes"][node["mesh"]]["primitives"][0]
        pos = array(prim["attributes"]["POSITION"]).astype(np.float64) @ back.T
        out[node["name"]] = Mesh(pos.astype(np.float32), array(prim["indices"]).reshape(-1, 3))
    return out


def _read_ply(path: Path) -> Mesh:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    nv = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    nf = int(next(h for h in header if h.startswith("element face")).split()[-1])
    vert = np.frombuffer(data, [("p", "<f4", 3), ("c", "u1", 3)], nv, end)
    faces = np.frombuffer(data, [("n", "u1"), ("i", "<i4", 3)], nf, end + vert.nbytes)
    return Mesh(vert["p"].copy(), faces["i"].astype(np.uint32))


def _read_stl(path: Path) -> Mesh:
    data = path.read_bytes()
    (count,) = struct.unpack_from("<I", data, 80)
    rec = np.frombuffer(data, [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")], count, 84)
    corners = rec["v"].reshape(-1, 3)
    verts, index = np.unique(corners, axis=0, return_inverse=True)
    return Mesh(verts, index.reshape(-1, 3).astype(np.uint32))


def _read_obj(path: Path) -> Mesh:
    verts, faces = [], []
    for line in path.read_text(encoding="ascii").splitlines():
        if line.startswith("v "):
            verts.append(line[2:])
        elif line.startswith("f "):
            faces.append(line[2:])
    v = np.array(" ".join(verts).split(), dtype=np.float32).reshape(-1, 3)
    f = np.array(" ".join(faces).split(), dtype=np.int64).reshape(-1, 3) - 1
    return Mesh(v, f.astype(np.uint32))

"""Small OME-Zarr label images and BrainGlobe atlas folders, written by test code.

OME-Zarr stores of format 2 (NGFF 0.4) are written with ``zarr`` itself; stores of format 3
(NGFF 0.5, BrainGlobe version 3) are written here byte by byte from the Zarr 3 specification
(``zarr.json`` + gzip chunks), so the same fixture exists under zarr 2 (Python 3.11) and zarr 3.
The BrainGlobe layouts follow brainglobe-atlasapi's ``descriptors.py`` and its writers
(``wrapup.py``: ``manifest.json``, ``terminology.csv``; ``stacks.py``: anatomical axes).
"""

from __future__ import annotations

import csv
import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np

#: BrainGlobe's OME-Zarr axes for orientation asr (stacks.py's BG_OME_ZARR_AXES).
BG_AXES = [
    {"name": n, "type": "space", "unit": "millimeter",
     "orientation": {"type": "anatomical", "value": v}}
    for n, v in (("z", "anterior-to-posterior"), ("y", "superior-to-inferior"),
                 ("x", "right-to-left"))
]  # fmt: skip


def write_zarr3_array(path: Path, data: np.ndarray, chunks: tuple[int, ...]) -> None:
    """A Zarr format 3 array: ``bytes`` (little endian) + ``gzip`` codecs, ``c/`` chunk keys."""
    path.mkdir(parents=True, exist_ok=True)
    meta = {
        "zarr_format": 3, "node_type": "array", "shape": list(data.shape),
        "data_type": str(data.dtype),
        "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": list(chunks)}},
        "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
        "fill_value": 0,
        "codecs": [{"name": "bytes", "configuration": {"endian": "little"}},
                   {"name": "gzip", "configuration": {"level": 1}}],
        "attributes": {},
    }  # fmt: skip
    (path / "zarr.json").write_text(json.dumps(meta))
    grid = [-(-n // c) for n, c in zip(data.shape, chunks, strict=True)]
    for index in np.ndindex(*grid):
        block = np.zeros(chunks, dtype=data.dtype.newbyteorder("<"))
        src = tuple(slice(i * c, min((i + 1) * c, n))
                    for i, c, n in zip(index, chunks, data.shape, strict=True))  # fmt: skip
        part = data[src]
        block[tuple(slice(0, s) for s in part.shape)] = part
        file = path.joinpath("c", *map(str, index))
        file.parent.mkdir(parents=True, exist_ok=True)
        file.write_bytes(gzip.compress(block.tobytes()))


def multiscales(axes: list[dict], scales: list[list[float]], shifts: list[list[float]]) -> dict:
    """NGFF ``multiscales`` metadata: one dataset per level, named 0, 1, ..."""
    return {
        "version": "0.4", "axes": axes, "name": "labels",
        "datasets": [
            {"path": str(n), "coordinateTransformations": [
                {"type": "scale", "scale": s}, {"type": "translation", "translation": t}]}
            for n, (s, t) in enumerate(zip(scales, shifts, strict=True))
        ],
    }  # fmt: skip


def write_ome_zarr3(path: Path, levels: list[np.ndarray], ms: dict, extra: dict | None = None,
                    chunks: tuple[int, ...] = (4, 4, 4)) -> Path:  # fmt: skip
    """An NGFF 0.5 multiscale group (Zarr format 3)."""
    path.mkdir(parents=True, exist_ok=True)
    ome = {"version": "0.5", "multiscales": [{k: v for k, v in ms.items() if k != "version"}]}
    ome.update(extra or {})
    group = {"zarr_format": 3, "node_type": "group", "attributes": {"ome": ome}}
    (path / "zarr.json").write_text(json.dumps(group))
    for n, data in enumerate(levels):
        write_zarr3_array(path / str(n), data, chunks)
    return path


def write_ome_zarr2(path: Path, levels: list[np.ndarray], ms: dict, extra: dict | None = None,
                    chunks: tuple[int, ...] = (4, 4, 4)) -> Path:  # fmt: skip
    """An NGFF 0.4 multiscale group (Zarr format 2), written with zarr (2 or 3)."""
    import zarr

    major = int(zarr.__version__.split(".")[0])
    root = zarr.open_group(str(path), mode="w", **({"zarr_format": 2} if major >= 3 else {}))
    for n, data in enumerate(levels):
        if major >= 3:
            a = root.create_array(str(n), shape=data.shape, chunks=chunks, dtype=data.dtype)
            a[...] = data
        else:
            root.create_dataset(str(n), data=data, chunks=chunks)
    root.attrs.update({"multiscales": [ms], **(extra or {})})
    return path


# --------------------------------------------------------------------------- BrainGlobe

#: id, acronym, name, rgb, structure_id_path: root and grey and Isocortex have no voxels.
STRUCTURES: list[tuple[int, str, str, list[int], list[int]]] = [
    (997, "root", "root", [255, 255, 255], [997]),
    (8, "grey", "Basic cell groups and regions", [191, 218, 227], [997, 8]),
    (315, "Isocortex", "Isocortex", [112, 255, 113], [997, 8, 315]),
    (385, "VISp", "Primary visual area", [8, 133, 140], [997, 8, 315, 385]),
    (985, "MOp", "Primary motor area", [31, 157, 90], [997, 8, 315, 985]),
    (614454277, "MOs6x", "Secondary motor area, deep", [40, 170, 100], [997, 8, 315, 614454277]),
    (1009, "fiber tracts", "fiber tracts", [204, 204, 204], [997, 1009]),
    (3_000_000_000, "BIG", "Beyond int32", [200, 20, 20], [997, 3_000_000_000]),
]
#: Array shape (axis 0 anterior->posterior, 1 superior->inferior, 2 right->left), um per axis.
SHAPE = (6, 5, 4)
RESOLUTION_UM = [10.0, 20.0, 40.0]


def bg_annotation() -> np.ndarray:
    """The annotation (uint32, asr): a few voxels per structure at known array indices."""
    a = np.zeros(SHAPE, dtype=np.uint32)
    a[0, 0, 0] = 385
    a[1:3, 1, 1] = 985
    a[5, 4, 3] = 614454277
    a[2, 2, 2:4] = 1009
    a[4, 3, 0] = 3_000_000_000
    return a


def write_brainglobe_classic(folder: Path) -> Path:
    """metadata.json, structures.json, annotation.tiff (descriptors.py's file names)."""
    import tifffile

    folder.mkdir(parents=True, exist_ok=True)
    meta = {"name": "test_mouse", "citation": "unpublished", "atlas_link": "", "species":
            "Mus musculus", "symmetric": False, "resolution": RESOLUTION_UM,
            "orientation": "asr", "shape": list(SHAPE), "version": "1.2",
            "additional_references": []}  # fmt: skip
    (folder / "metadata.json").write_text(json.dumps(meta))
    structures = [{"id": i, "acronym": a, "name": n, "rgb_triplet": c, "structure_id_path": p}
                  for i, a, n, c, p in STRUCTURES]  # fmt: skip
    (folder / "structures.json").write_text(json.dumps(structures))
    tifffile.imwrite(folder / "annotation.tiff", bg_annotation(), photometric="minisblack")
    return folder


def write_brainglobe_v3(root: Path) -> Path:
    """The version 3 tree under ``root``; returns the atlas folder holding manifest.json."""

    def component(kind: str, name: str) -> dict[str, Any]:
        return {"name": name, "version": "1.0", "location": f"/{kind}/{name}/1_0"}

    template = component("templates", "test-mouse-template")
    terminology = component("terminologies", "test-mouse-terminology")
    annotation = {**component("annotation-sets", "test-mouse-annotation"),
                  "template": template, "terminology": terminology}  # fmt: skip
    space = {**component("coordinate-spaces", "test-mouse-space"), "template": template}
    atlas = root / "atlases" / "test_mouse_10um" / "1_0"
    atlas.mkdir(parents=True)
    manifest = {"name": "test_mouse", "location": "/atlases/test_mouse_10um/1_0",
                "citation": "unpublished", "atlas_link": "", "species": "Mus musculus",
                "symmetric": False, "resolution": RESOLUTION_UM, "orientation": "asr",
                "version": "1.0", "shape": list(SHAPE), "additional_references": [],
                "atlas_packager": "tests", "coordinate_space": space,
                "terminology": terminology, "annotation_set": annotation,
                "template": template}  # fmt: skip
    (atlas / "manifest.json").write_text(json.dumps(manifest, indent=4))
    term = root / terminology["location"].lstrip("/")
    term.mkdir(parents=True)
    with open(term / "terminology.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["identifier", "parent_identifier", "annotation_value", "name",
                    "abbreviation", "color_hex_triplet", "root_identifier_path"])  # fmt: skip
        for i, a, n, c, p in STRUCTURES:
            hexa = "#" + "".join(f"{v:02X}" for v in c)
            w.writerow([i, p[-2] if len(p) > 1 else "", i, n, a, hexa, str(p)])
    cs = root / space["location"].lstrip("/")
    cs.mkdir(parents=True)
    (cs / "manifest.json").write_text(json.dumps(space))
    scales = [[r / 1000 for r in RESOLUTION_UM], [2 * r / 1000 for r in RESOLUTION_UM]]
    shifts = [[0.0] * 3, [r / 2000 for r in RESOLUTION_UM]]
    a = bg_annotation()
    ms = multiscales(BG_AXES, scales, shifts)
    where = root / annotation["location"].lstrip("/") / "annotations_compressed.ome.zarr"
    write_ome_zarr3(where, [a, a[::2, ::2, ::2].copy()], ms, chunks=(4, 4, 4))
    return atlas

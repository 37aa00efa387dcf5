"""Generated inputs for benchmarks/omezarr.py: an OME-Zarr cell segmentation written slab by
slab (never whole in memory) and an Allen-like BrainGlobe atlas (classic layout).

    .venv/bin/python benchmarks/atlas_inputs.py cells OUT.ome.zarr [--shape 512 1024 1024]
    .venv/bin/python benchmarks/atlas_inputs.py allen OUT_FOLDER [--shape 528 320 456]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: The Allen mouse ontology's largest id (a layer of the secondary motor area).
ALLEN_MAX_ID = 614454277


def write_cells(out: Path, shape_zyx: tuple[int, int, int], cells: int, seed: int = 1) -> Path:
    """``out/labels/cells``: ellipsoidal cells of radius 5-14 voxels, ids 1..cells, uint32,
    chunks 64^3, two pyramid levels (0.5 x 0.25 x 0.25 um, then 2x coarser), image-label
    colours for the first 100 cells. Written one slab of 64 z at a time."""
    import zarr

    rng = np.random.default_rng(seed)
    nz, ny, nx = shape_zyx
    centres = rng.uniform([0, 0, 0], [nz, ny, nx], size=(cells, 3))
    radii = rng.uniform(5, 14, size=(cells, 3)) * [0.6, 1, 1]
    labels = out / "labels" / "cells"
    major = int(zarr.__version__.split(".")[0])
    fmt = {"zarr_format": 2} if major >= 3 else {}
    root = zarr.open_group(str(labels), mode="w", **fmt)
    chunk = (64, 64, 64)
    arrays = []
    for level in range(2):
        f = 2**level
        shape = (nz // f, ny // f, nx // f)
        if major >= 3:
            arrays.append(root.create_array(str(level), shape=shape, chunks=chunk, dtype="u4"))
        else:
            arrays.append(root.create_dataset(str(level), shape=shape, chunks=chunk, dtype="u4"))
    lo_z = np.floor(centres[:, 0] - radii[:, 0]).astype(int)
    hi_z = np.ceil(centres[:, 0] + radii[:, 0]).astype(int)
    for z0 in range(0, nz, 64):
        slab = np.zeros((min(64, nz - z0), ny, nx), np.uint32)
        for n in np.flatnonzero((hi_z >= z0) & (lo_z < z0 + 64)):
            c, r = centres[n], radii[n]
            lo = np.maximum(np.floor(c - r).astype(int), [z0, 0, 0])
            hi = np.minimum(np.ceil(c + r).astype(int) + 1, [z0 + slab.shape[0], ny, nx])
            if np.any(hi <= lo):
                continue
            z, y, x = np.ogrid[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
            inside = ((z - c[0]) / r[0]) ** 2 + ((y - c[1]) / r[1]) ** 2 + ((x - c[2]) / r[2]) ** 2
            box = slab[lo[0] - z0 : hi[0] - z0, lo[1] : hi[1], lo[2] : hi[2]]
            box[(inside <= 1) & (box == 0)] = n + 1
        arrays[0][z0 : z0 + slab.shape[0]] = slab
        arrays[1][z0 // 2 : (z0 + slab.shape[0]) // 2] = slab[::2, ::2, ::2]
    um = [0.5, 0.25, 0.25]
    datasets = [
        {"path": str(level), "coordinateTransformations": [
            {"type": "scale", "scale": [s * 2**level for s in um]},
            {"type": "translation", "translation": [s * (2**level - 1) / 2 for s in um]}]}
        for level in range(2)
    ]  # fmt: skip
    axes = [{"name": a, "type": "space", "unit": "micrometer"} for a in "zyx"]
    colors = [{"label-value": int(v), "rgba": [int(c) for c in rng.integers(40, 255, 3)] + [255]}
              for v in range(1, min(cells, 100) + 1)]  # fmt: skip
    root.attrs.update({
        "multiscales": [{"version": "0.4", "name": "cells", "axes": axes, "datasets": datasets}],
        "image-label": {"version": "0.4", "colors": colors},
    })  # fmt: skip
    return labels


def allen_like_tree(leaves: int, seed: int = 2) -> list[dict]:
    """A BrainGlobe structures list: root 997, 12 regions, 8 areas each, ``leaves`` leaf
    structures spread over the areas; ids up to 614454277 (the last leaf's)."""
    rng = np.random.default_rng(seed)
    ids = rng.choice(np.arange(1000, ALLEN_MAX_ID), size=12 + 96 + leaves, replace=False)
    ids[-1] = ALLEN_MAX_ID
    out = [{"id": 997, "acronym": "root", "name": "root", "rgb_triplet": [255, 255, 255],
            "structure_id_path": [997]}]  # fmt: skip

    def add(i: int, acronym: str, name: str, path: list[int]) -> None:
        rgb = [int(c) for c in rng.integers(30, 256, 3)]
        entry = {"id": i, "acronym": acronym, "name": name, "rgb_triplet": rgb}
        out.append({**entry, "structure_id_path": [*path, i]})

    regions = [int(v) for v in ids[:12]]
    areas = [int(v) for v in ids[12:108]]
    for r, rid in enumerate(regions):
        add(rid, f"R{r}", f"Region {r}", [997])
        for a in range(8):
            add(areas[r * 8 + a], f"R{r}A{a}", f"Region {r} area {a}", [997, rid])
    for n, lid in enumerate(int(v) for v in ids[108:]):
        area = n * 96 // leaves  # consecutive leaves share an area (a wedge: see below)
        add(lid, f"R{area // 8}A{area % 8}L{n}", f"Region {area // 8} area {area % 8} part {n}",
            [997, regions[area // 8], areas[area]])  # fmt: skip
    return out


def write_allen_like(out: Path, shape: tuple[int, int, int], leaves: int = 1200) -> Path:
    """A classic BrainGlobe folder (asr, 25 um): an ellipsoidal brain cut into ``leaves``
    Voronoi cells on an 8x coarser grid, one leaf structure each."""
    import tifffile

    structures = allen_like_tree(leaves)
    leaf_ids = np.array([s["id"] for s in structures[-leaves:]], dtype=np.uint32)
    rng = np.random.default_rng(3)
    coarse = tuple(-(-n // 8) for n in shape)
    grid = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in coarse], indexing="ij"), -1)
    centre = np.array(coarse) / 2
    inside = (((grid - centre) / (centre * 0.95)) ** 2).sum(-1) <= 1
    points = grid[inside]
    seeds = points[rng.choice(len(points), leaves, replace=False)]
    angle = np.arctan2(seeds[:, 0] - centre[0], seeds[:, 2] - centre[2])  # around the s axis
    seeds = seeds[np.argsort(angle)]  # regions and their areas are wedges
    nearest = np.empty(len(points), np.int64)
    for start in range(0, len(points), 512):
        d = ((points[start : start + 512, None, :] - seeds[None]) ** 2).sum(-1)
        nearest[start : start + 512] = d.argmin(1)
    small = np.zeros(coarse, np.uint32)
    small[inside] = leaf_ids[nearest]
    big = small.repeat(8, 0).repeat(8, 1).repeat(8, 2)[: shape[0], : shape[1], : shape[2]]
    out.mkdir(parents=True, exist_ok=True)
    meta = {"name": "allenlike_mouse", "citation": "unpublished", "atlas_link": "",
            "species": "Mus musculus", "symmetric": False, "resolution": [25.0, 25.0, 25.0],
            "orientation": "asr", "shape": list(shape), "version": "1.0",
            "additional_references": []}  # fmt: skip
    (out / "metadata.json").write_text(json.dumps(meta))
    (out / "structures.json").write_text(json.dumps(structures))
    tifffile.imwrite(out / "annotation.tiff", np.ascontiguousarray(big), photometric="minisblack")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=["cells", "allen"])
    parser.add_argument("out", type=Path)
    parser.add_argument("--shape", type=int, nargs=3)
    parser.add_argument("--count", type=int, help="cells or leaf structures")
    args = parser.parse_args()
    if args.kind == "cells":
        print(write_cells(args.out, tuple(args.shape or (512, 1024, 1024)), args.count or 20000))
    else:
        print(write_allen_like(args.out, tuple(args.shape or (528, 320, 456)), args.count or 1200))


if __name__ == "__main__":
    main()

"""How surfaces look where structures touch and where a clip opens them (issue 17, items 4, 6).

Neighbours' meshes share their interface exactly (convert/mesh), so every shared face is two
coincident triangles. Rendered as they are, a camera ray through a translucent interface finds
both at the same distance and, where Cycles computes the same distance for both to the last
bit, skips the second (its transparent bounce resumes just beyond the first): about half the
interface layers go missing, pixel by pixel, as speckle; opaque faces fight. The fields here
are small (1 mm voxels, a few structures), rendered by ``label-volumes render`` at 64-96 px
in the draft preset, and colours are compared in 8-bit sRGB levels, blended in linear light.

Speckle is the share of silhouette pixels that differ from the median of their 3x3
neighbourhood by more than 20 levels (:func:`speckle.speckle` with ``levels=20``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from speckle import speckle

from label_volumes.convert.colors import linear_to_srgb, srgb_to_linear

from helpers import read_rgb_levels, run

pytestmark = pytest.mark.render

TOL = 4.0  # 8-bit levels
SPECKLE_LEVELS = 20.0
SPECKLE_MAX = 0.005
SLAB = 6  # voxels (1 mm) through each stacked slab


def _convert(folder: Path, labels: np.ndarray, colors: dict[int, tuple[int, int, int]]) -> Path:
    """``labels`` (x, y, z; 1 mm voxels, centred on the origin) written with SimpleITK and
    converted with its meshes into ``folder``/atlas."""
    import SimpleITK as sitk

    from label_volumes.convert.mesh.export import MeshOptions
    from label_volumes.convert.pipeline import ConvertOptions, convert

    folder.mkdir(parents=True, exist_ok=True)
    img = sitk.GetImageFromArray(np.ascontiguousarray(labels.transpose(2, 1, 0)))
    img.SetOrigin(tuple(-(np.array(labels.shape, float) - 1) / 2))
    sitk.WriteImage(img, str(folder / "field.mha"))
    table = folder / "field.txt"
    table.write_text("".join(f"{v},s{v},{r},{g},{b}\n" for v, (r, g, b) in colors.items()))
    options = ConvertOptions(colors=table, treat_as_labels=True, meshes=MeshOptions())
    convert(folder / "field.mha", folder / "atlas", options)
    return folder / "atlas"


@pytest.fixture(scope="module")
def slabs(tmp_path_factory) -> tuple[Path, dict[int, tuple[int, int, int]]]:
    """Four 30 x 30 x 6 mm slabs stacked along z (label 1 at the bottom): three shared faces,
    each seen face-on from above."""
    a = np.zeros((38, 38, 4 * SLAB + 8), np.uint8)
    for k in range(4):
        a[4:34, 4:34, 4 + k * SLAB : 4 + (k + 1) * SLAB] = k + 1
    rng = np.random.default_rng(7)
    colors = {v: tuple(int(c) for c in rng.integers(30, 230, 3)) for v in range(1, 5)}
    return _convert(tmp_path_factory.mktemp("slabs"), a, colors), colors


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> tuple[Path, dict[int, tuple[int, int, int]]]:
    """A sphere (label 1, radius 12 mm, centre z = +8 mm) above a cube (label 2, 12 mm, its
    top at z = -10 mm), apart: a camera above sees the cube through the sphere."""
    x, y, z = np.meshgrid(*(np.arange(n) - (n - 1) / 2 for n in (40, 40, 48)), indexing="ij")
    a = np.zeros(x.shape, np.uint8)
    a[x**2 + y**2 + (z - 8) ** 2 <= 12**2] = 1
    a[(np.abs(x) <= 6) & (np.abs(y) <= 6) & (z >= -22) & (z <= -10)] = 2
    colors = {1: (40, 90, 220), 2: (230, 150, 30)}
    return _convert(tmp_path_factory.mktemp("sphere"), a, colors), colors


def render(capsys, atlas: Path, out: Path, *args: str, size: int = 96) -> np.ndarray:
    """``label-volumes render`` of ``atlas``: surfaces only, on white; RGB levels."""
    code, _, err = run(capsys, "render", str(atlas), "-o", str(out), "--size", str(size),
                       str(size), "--preset", "draft", "--look", "surface", *args)  # fmt: skip
    assert code == 0, err
    return read_rgb_levels(out)


def over(alpha: float, *layers: tuple[int, int, int]) -> np.ndarray:
    """Translucent layers of ``alpha`` (nearest first) over white, blended in linear light:
    the expected 8-bit sRGB pixel."""
    result = np.ones(3)
    for rgb in reversed(layers):
        lin = np.array([float(srgb_to_linear(c / 255.0)) for c in rgb])
        result = alpha * lin + (1.0 - alpha) * result
    return np.array([255.0 * float(linear_to_srgb(v)) for v in result])


def centre(px: np.ndarray) -> np.ndarray:
    """Mean RGB of the 2 x 2 pixels at the image centre."""
    h, w = px.shape[0] // 2, px.shape[1] // 2
    return px[h - 1 : h + 1, w - 1 : w + 1].mean(axis=(0, 1))


def eroded(mask: np.ndarray, steps: int) -> np.ndarray:
    """``mask`` without the pixels within ``steps`` pixels (in x or y) of its outside."""
    out = mask.copy()
    for _ in range(steps):
        inner = out.copy()
        inner[1:] &= out[:-1]
        inner[:-1] &= out[1:]
        inner[:, 1:] &= out[:, :-1]
        inner[:, :-1] &= out[:, 1:]
        out = inner
    return out


def test_touching_translucent_surfaces_show_each_shared_face_once(capsys, slabs, tmp_path):
    """The slabs from above (a standard view, the shared faces face-on), 0.3 opaque, 16
    samples: no speckle, and at the centre exactly four layers, one per slab (its face
    nearest the camera). Before: speckle 4.9 % (7.9 % at 4 samples), layers missing."""
    atlas, colors = slabs
    px = render(capsys, atlas, tmp_path / "slabs.png", "--view", "superior",
                "--surface-opacity", "0.3", "--samples", "16")  # fmt: skip
    assert speckle(px, SPECKLE_LEVELS) < SPECKLE_MAX
    layers = [colors[k] for k in (4, 3, 2, 1)]
    assert centre(px) == pytest.approx(over(0.3, *layers), abs=TOL)


def test_opaque_surfaces_cut_open_show_the_cut_structure_where_neighbours_touch(
    capsys, slabs, tmp_path
):
    """Opaque, a clip through the middle of the top slab, seen from above: the top slab's
    inner face where it lies on the next slab, flat in its own colour (before: a fight with
    the next slab's coincident face, speckle 48 %)."""
    atlas, colors = slabs
    px = render(capsys, atlas, tmp_path / "cut.png", "--view", "superior",
                "--clip-plane", "0", "0", "9", "0", "0", "-1", "--samples", "16")  # fmt: skip
    assert speckle(px, SPECKLE_LEVELS) < SPECKLE_MAX
    assert centre(px) == pytest.approx(np.array(colors[4], float), abs=TOL)


@pytest.mark.parametrize("shading", ["emission", "lit"])
def test_clipped_translucent_surface_shows_its_far_inner_face(capsys, sphere, tmp_path, shading):
    """The sphere cut in half by a plane through its centre keeping its far (lower) half, the
    camera above looking into the cut: inside the cut the far half's inner face shows, one
    layer, over the cube below it (before: the sphere vanished there, background showed)."""
    atlas, colors = sphere
    args = ["--view", "superior", "--surface-opacity", "0.5", "--shading", shading]
    whole = render(capsys, atlas, tmp_path / "whole.png", *args, size=64)
    cut = render(capsys, atlas, tmp_path / "cut.png", *args, "--clip-plane", "0", "0", "8",
                 "0", "0", "-1", size=64)  # fmt: skip
    inside = eroded(whole.min(axis=-1) < 250, 2)  # the sphere's silhouette but its rim
    background = cut.min(axis=-1) >= 250
    assert inside.sum() > 1000
    assert (inside & background).sum() <= 0.01 * inside.sum()
    if shading == "emission":
        assert centre(cut) == pytest.approx(over(0.5, colors[1], colors[2]), abs=TOL)

"""Still images in every format their extension names, and paths whose braces Blender would
read as templates, written literally (split from test_render_settings.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_render_settings import _scene_with_camera, cfg

from label_volumes.addon.render.still import render_still
from label_volumes.convert.colors import srgb_to_linear
from label_volumes.convert.errors import ArgumentError


def _pixels(bpy, path: Path) -> tuple[np.ndarray, str]:
    """An image file's float pixels (as Blender reads them) and its format."""
    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        px = np.empty(w * h * image.channels, dtype=np.float32)
        image.pixels.foreach_get(px)
        return px.reshape(h, w, image.channels), image.file_format
    finally:
        bpy.data.images.remove(image)


@pytest.mark.render
@pytest.mark.parametrize(
    ("name", "magic", "file_format", "preset"),
    [
        ("x.jpg", b"\xff\xd8\xff", "JPEG", "draft"),
        ("x.JPEG", b"\xff\xd8\xff", "JPEG", "final"),
        ("x.exr", b"\x76\x2f\x31\x01", "OPEN_EXR", "final"),
        ("x.tif", b"II*\x00", "TIFF", "draft"),
    ],
)
def test_render_still_writes_the_format_its_extension_names(
    blender, tmp_path: Path, name, magic, file_format, preset
) -> None:
    """render_still(x.jpg) used to write PNG data named .jpg. Denoised (final) renders are
    cropped in their own format; the scene's PNG settings are restored afterwards."""
    scene = _scene_with_camera(blender)
    cfg(scene, preset=preset, size=(24, 20), background=(0.2, 0.5, 0.8))
    out = render_still(scene, tmp_path / name)
    assert out.read_bytes()[: len(magic)] == magic
    px, fmt = _pixels(blender, out)
    assert fmt == file_format and px.shape[:2] == (20, 24)
    want = srgb_to_linear((0.2, 0.5, 0.8)) if file_format == "OPEN_EXR" else (0.2, 0.5, 0.8)
    np.testing.assert_allclose(px[..., :3].reshape(-1, 3).mean(0), want, atol=3 / 255)
    assert scene.render.image_settings.file_format == "PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_render_still_refuses_an_unknown_extension(blender, tmp_path: Path) -> None:
    scene = _scene_with_camera(blender)
    with pytest.raises(ArgumentError) as caught:
        render_still(scene, tmp_path / "x.bmp")
    assert str(caught.value) == (
        f"cannot write the image {tmp_path / 'x.bmp'}: extension '.bmp'; use one of "
        ".png, .jpg, .jpeg, .exr, .tif, .tiff"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.render
@pytest.mark.parametrize("relative", ["run{1}/x.png", "brain{{x}}.png", "a{blend_name}.png"])
def test_braces_in_paths_are_literal(blender, tmp_path: Path, relative: str) -> None:
    """Blender 5 reads {...} in render paths as templates: 'run{1}' failed to parse and
    'brain{{x}}.png' left a hidden partial file named with single braces."""
    scene = _scene_with_camera(blender)
    cfg(scene, preset="draft", size=(16, 16))
    dest = tmp_path / relative
    dest.parent.mkdir(exist_ok=True)
    assert render_still(scene, dest) == dest.resolve()
    assert dest.read_bytes()[:4] == b"\x89PNG"
    every = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert every == [relative]

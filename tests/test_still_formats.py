"""Still images in every format their extension names, the same bytes for the same render in
each, and paths whose braces Blender would read as templates, written literally (split from
test_render_settings.py)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
from test_render_settings import _scene_with_camera, cfg

from label_volumes.addon.image.metadata import (
    drop_volatile_metadata,
    without_volatile_metadata,
)
from label_volumes.addon.render import still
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


# What differs between two renders as Blender writes them: Cycles' times (EXR attributes, JPEG
# comments) and OpenImageIO's TIFF DateTime (the wall clock, to the second).
_CYCLES_TIME = re.compile(rb"cycles\.ViewLayer\.(render|synchronization|total)_time")
_TIFF_DATE = re.compile(rb"\d{4}:\d\d:\d\d \d\d:\d\d:\d\d")


def _volatile(data: bytes) -> bool:
    return bool(_CYCLES_TIME.search(data) or _TIFF_DATE.search(data))


@pytest.mark.render
@pytest.mark.parametrize("preset", ["draft", "final"])  # final: denoised, cropped through imbuf
def test_exr_tiff_and_jpeg_renders_give_the_same_bytes(
    blender, tmp_path: Path, monkeypatch, preset: str
) -> None:
    """Issue 19: pixel-identical renders were never byte-identical (Cycles' render times, the
    TIFF's date). What Blender wrote is kept (before the metadata goes) to show that it did
    differ, and that the file written has exactly its pixels and still opens."""
    as_written: dict[Path, bytes] = {}

    def keeping(path: Path, file_format: str) -> bool:
        as_written[Path(path)] = Path(path).read_bytes()
        return drop_volatile_metadata(path, file_format)

    monkeypatch.setattr(still, "drop_volatile_metadata", keeping)
    scene = _scene_with_camera(blender)
    cfg(scene, preset=preset, size=(24, 20), background=(0.2, 0.5, 0.8))
    names = ("x.exr", "x.tif", "x.jpg")
    runs = []
    for run in ("one", "two"):
        (tmp_path / run).mkdir()
        runs.append({n: render_still(scene, tmp_path / run / n).read_bytes() for n in names})
        time.sleep(1.1)  # TIFF's DateTime counts seconds
    written = list(as_written.values())
    assert len(written) == 6 and written[1] != written[4]  # the TIFFs' dates differed
    for name, raw in zip(names, written[:3], strict=True):
        out = tmp_path / "one" / name
        assert runs[0][name] == runs[1][name], name
        cropped_exr = preset == "final" and name == "x.exr"  # imbuf rewrote it without any
        assert (_volatile(raw) or cropped_exr) and not _volatile(out.read_bytes()), name
        (tmp_path / f"raw_{name}").write_bytes(raw)
        px, fmt = _pixels(blender, out)
        want, want_fmt = _pixels(blender, tmp_path / f"raw_{name}")
        assert fmt == want_fmt and px.shape[:2] == (20, 24)
        assert np.array_equal(px, want), name
    assert b"cycles.ViewLayer.samples" in runs[0]["x.exr"] or preset == "final"  # kept


def test_tiff_date_goes_from_either_byte_order_keeping_the_pixels(tmp_path: Path) -> None:
    """TIFF directories are edited in place: the DateTime entry and its text become zeros, every
    other tag (and so every offset) stays; read back by tifffile, an independent reader."""
    tifffile = pytest.importorskip("tifffile")
    image = np.arange(20 * 24 * 3, dtype=np.uint8).reshape(20, 24, 3)
    for order in ("<", ">"):
        path = tmp_path / f"x{order == '>'}.tif"
        tifffile.imwrite(path, image, byteorder=order, datetime=True, compression="zlib")
        before = path.read_bytes()
        assert drop_volatile_metadata(path, "TIFF")
        after = path.read_bytes()
        assert len(after) == len(before) and _TIFF_DATE.search(before)
        assert not _TIFF_DATE.search(after)
        with tifffile.TiffFile(path) as tif:
            tags = {tag.name for tag in tif.pages[0].tags.values()}
            np.testing.assert_array_equal(tif.asarray(), image)
        assert "DateTime" not in tags and {"Software", "Compression"} <= tags
        assert not drop_volatile_metadata(path, "TIFF")  # nothing left to drop


def test_files_laid_out_otherwise_are_left_as_written(tmp_path: Path) -> None:
    """A multi-part EXR (Blender writes single-part), a BigTIFF, a cut-off TIFF, a PNG: never
    touched."""
    multipart = b"\x76\x2f\x31\x01" + (2 | 0x1000).to_bytes(4, "little") + b"\0" * 16
    bigtiff = b"II+\0" + b"\0" * 16
    cut_tiff = b"II*\0\x08\0"  # its first directory's offset cut off
    cases = [(multipart, "OPEN_EXR"), (bigtiff, "TIFF"), (cut_tiff, "TIFF"), (b"\x89PNG", "PNG")]
    for data, file_format in cases:
        path = tmp_path / "x"
        path.write_bytes(data)
        assert not drop_volatile_metadata(path, file_format)
        assert path.read_bytes() == data
    with pytest.raises(ValueError, match="multi-part"):
        without_volatile_metadata(multipart, "OPEN_EXR")

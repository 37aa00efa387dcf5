"""PNG round trips through addon.png (what render crops and the pixel tests rely on), checked
against a PNG codec written here with zlib alone (addon.png reads and writes through VTK, whose
row 0 is the bottom of the picture: a round trip through it alone cannot see a flipped image)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from label_volumes.addon.image.png import read_png, to_levels, write_png

COLOR_TYPES = {3: 2, 4: 6}  # channels -> PNG colour type (truecolour, truecolour with alpha)


def _chunks(data: bytes) -> dict[bytes, bytes]:
    """The chunks of a PNG file by type, IDAT chunks joined."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks: dict[bytes, bytes] = {}
    at = 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at : at + 4])
        kind, body = data[at + 4 : at + 8], data[at + 8 : at + 8 + length]
        (crc,) = struct.unpack(">I", data[at + 8 + length : at + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        chunks[kind] = chunks.get(kind, b"") + body
        at += 12 + length
    return chunks


def _decode_png(data: bytes) -> np.ndarray:
    """A non-interlaced 8- or 16-bit RGB(A) PNG as (H, W, C), row 0 the file's first row (the
    top of the picture), undoing every filter type of the PNG specification."""
    chunks = _chunks(data)
    w, h, depth, color_type, _, _, interlace = struct.unpack(">IIBBBBB", chunks[b"IHDR"])
    assert interlace == 0 and depth in (8, 16) and color_type in COLOR_TYPES.values()
    channels = {2: 3, 6: 4}[color_type]
    bpp = channels * depth // 8  # bytes per pixel
    raw = zlib.decompress(chunks[b"IDAT"])
    stride = w * bpp
    rows, prior = [], bytearray(stride)
    for y in range(h):
        start = y * (stride + 1)
        kind, line = raw[start], bytearray(raw[start + 1 : start + 1 + stride])
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prior[x]
            c = prior[x - bpp] if x >= bpp else 0
            if kind == 1:
                line[x] = (line[x] + a) & 0xFF
            elif kind == 2:
                line[x] = (line[x] + b) & 0xFF
            elif kind == 3:
                line[x] = (line[x] + (a + b) // 2) & 0xFF
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 0xFF
            else:
                assert kind == 0, kind
        rows.append(bytes(line))
        prior = line
    pixels = np.frombuffer(b"".join(rows), ">u2" if depth == 16 else np.uint8)
    return pixels.reshape(h, w, channels).astype(np.uint16 if depth == 16 else np.uint8)


def _encode_png(image: np.ndarray) -> bytes:
    """``image`` (H, W, C), row 0 at the top, as a PNG of unfiltered rows."""
    h, w, channels = image.shape
    depth = 16 if image.dtype == np.uint16 else 8
    big = image.astype(">u2" if depth == 16 else np.uint8)
    raw = b"".join(b"\0" + big[y].tobytes() for y in range(h))

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + body))
        return struct.pack(">I", len(body)) + kind + body + crc

    header = struct.pack(">IIBBBBB", w, h, depth, COLOR_TYPES[channels], 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )  # fmt: skip


def _image(channels: int, dtype) -> np.ndarray:
    rng = np.random.default_rng(3)
    image = rng.integers(0, np.iinfo(dtype).max, size=(5, 7, channels), dtype=dtype)
    image[0, 0] = 0  # markers in the top corners: a flip or a mirror moves them
    image[0, -1] = np.iinfo(dtype).max
    return image


@pytest.mark.parametrize(("channels", "dtype"), [(3, np.uint8), (4, np.uint8), (3, np.uint16)])
def test_round_trip_keeps_every_value_and_the_top_row(tmp_path, channels, dtype):
    image = _image(channels, dtype)
    path = tmp_path / "x.png"
    write_png(path, image)
    written = _decode_png(path.read_bytes())  # what another program sees in the file
    assert written.dtype == dtype and np.array_equal(written, image)  # row 0 is the top
    back = read_png(path)
    assert back.dtype == dtype and np.array_equal(back, image)
    other = tmp_path / "other.png"
    other.write_bytes(_encode_png(image))  # a file another program wrote, top row first
    assert np.array_equal(read_png(other), image)


@pytest.mark.parametrize(("channels", "dtype"), [(3, np.uint8), (4, np.uint8), (3, np.uint16)])
def test_levels_are_rgb_in_8_bit_units(channels, dtype):
    image = _image(channels, dtype)
    levels = to_levels(image)
    assert levels.dtype == np.float64 and levels.shape == (5, 7, 3)  # alpha left out
    per_level = 65535 / 255 if dtype == np.uint16 else 1  # 257 16-bit steps per 8-bit level
    np.testing.assert_allclose(levels, image[..., :3] / per_level, rtol=1e-12)
    assert levels[0, 0].tolist() == [0.0, 0.0, 0.0]
    assert levels[0, -1].tolist() == pytest.approx([255.0, 255.0, 255.0], rel=1e-12)


def test_not_a_png(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(OSError, match="not a readable PNG"):
        read_png(bad)
    with pytest.raises(OSError, match=r"^not a readable PNG file: .*missing\.png$"):
        read_png(tmp_path / "missing.png")

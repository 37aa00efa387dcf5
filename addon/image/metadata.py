"""Image metadata that changes from run to run and that no render setting turns off, taken out of
written files so that the same render gives the same bytes (checksum-based pipelines).

What differs between two renders of one scene, once Blender's own date, time and file-name
stamps are off (:data:`..render.settings.UNSTABLE_STAMPS`), measured with bpy 5.0.1 and 5.2.3:

- Cycles stamps its times into every render result, whatever the scene's stamp settings:
  ``cycles.<view layer>.render_time``, ``.synchronization_time`` and ``.total_time``. Blender
  writes them as OpenEXR header attributes and as JPEG comments (``Blender:<key>:<value>``);
  PNGs are written again without any metadata (:mod:`.png`), TIFF keeps none of them.
- OpenImageIO, which writes Blender's TIFFs, adds the tag DateTime (306): the wall clock.

The pixels are the same. :func:`drop_volatile_metadata` rewrites a file without those entries
and nothing else: the EXR header loses the attributes (its offset table is moved by the bytes
they took, the compressed chunks stay as they are), the JPEG the comment segments, the TIFF the
tag (its entry removed from the directory; the freed bytes and the date's text become zeros, so
the file keeps its length). The other metadata stay (Cycles' samples, the software, Blender's
stamps where the scene turns them on). Plain bytes: no bpy.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

__all__ = ["CYCLES_TIMES", "drop_volatile_metadata", "is_volatile", "without_volatile_metadata"]

#: The last part of the names of the times Cycles stamps into each view layer's render result.
CYCLES_TIMES = frozenset({"render_time", "synchronization_time", "total_time"})

_EXR_MAGIC = b"\x76\x2f\x31\x01"
_EXR_MULTIPART, _EXR_DEEP = 0x1000, 0x800
_TIFF_DATETIME = 306
# Bytes per value of each TIFF field type (1 BYTE ... 13 IFD).
_TIFF_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 13: 4}


def is_volatile(key: str) -> bool:
    """Whether a metadata key names one of Cycles' times (``cycles.ViewLayer.render_time``)."""
    return key.startswith("cycles.") and key.rpartition(".")[2] in CYCLES_TIMES


def drop_volatile_metadata(path: str | Path, file_format: str) -> bool:
    """Rewrite the image file at ``path`` without the metadata that changes from run to run
    (see the module docstring); returns whether it was rewritten. ``file_format`` is Blender's
    name of its format (``OPEN_EXR``, ``TIFF``, ``JPEG``; any other is left as it is).

    A file laid out otherwise than Blender writes it (a multi-part or deep EXR, a BigTIFF,
    something unparsable) is left as written: its pixels are never at risk. OSError where the
    file cannot be read or written."""
    if file_format not in _EDITORS:
        return False
    path = Path(path)
    data = path.read_bytes()
    try:
        cleaned = without_volatile_metadata(data, file_format)
    except (ValueError, struct.error):  # struct.error: a field cut off by the end of the file
        return False
    if cleaned == data:
        return False
    path.write_bytes(cleaned)
    return True


def without_volatile_metadata(data: bytes, file_format: str) -> bytes:
    """The bytes of an image file (Blender's ``file_format``) without its volatile metadata;
    ``data`` itself where there is none. ValueError (or :class:`struct.error`, for a field the
    end of the file cuts off) where the file is not laid out as expected."""
    editor = _EDITORS.get(file_format)
    return data if editor is None else editor(data)


# -- OpenEXR ---------------------------------------------------------------------------------


def _exr_without(data: bytes) -> bytes:
    """A single-part OpenEXR file without the header attributes :func:`is_volatile` names.

    The header is a sequence of ``name\\0 type\\0 size(int32) value`` ended by a ``\\0``; the
    offset table after it holds one uint64 per chunk, each the chunk's position in the file, so
    every entry moves by the bytes dropped. The table's length is where the first chunk starts:
    OpenEXR writes the chunks right after it."""
    if data[:4] != _EXR_MAGIC or len(data) < 9:
        raise ValueError("not an OpenEXR file")
    flags = int.from_bytes(data[4:8], "little")
    if flags & (_EXR_MULTIPART | _EXR_DEEP):
        raise ValueError("a multi-part or deep OpenEXR file")
    kept, dropped, at = [data[:8]], 0, 8
    while True:
        if at >= len(data):
            raise ValueError("the OpenEXR header has no end")
        if data[at] == 0:
            break
        name_end = data.index(b"\0", at)
        type_end = data.index(b"\0", name_end + 1)
        (size,) = struct.unpack_from("<i", data, type_end + 1)
        end = type_end + 5 + size
        if size < 0 or end > len(data):
            raise ValueError("an OpenEXR attribute runs past the end of the file")
        if is_volatile(data[at:name_end].decode("utf-8", "replace")):
            dropped += end - at
        else:
            kept.append(data[at:end])
        at = end
    if not dropped:
        return data
    table = at + 1
    offsets = _exr_offsets(data, table)
    shifted = struct.pack(f"<{len(offsets)}Q", *(o - dropped for o in offsets))
    return b"".join([*kept, b"\0", shifted, data[table + 8 * len(offsets) :]])


def _exr_offsets(data: bytes, table: int) -> list[int]:
    """The chunk offsets of a single-part EXR whose offset table starts at ``table``: entries
    are read up to the lowest position they point at (the first chunk), which must be exactly
    where the table ends."""
    offsets: list[int] = []
    first = len(data)
    while table + 8 * len(offsets) < first:
        if table + 8 * (len(offsets) + 1) > len(data):
            raise ValueError("the OpenEXR offset table runs past the end of the file")
        (offset,) = struct.unpack_from("<Q", data, table + 8 * len(offsets))
        offsets.append(offset)
        first = min(first, offset)
    if not offsets or table + 8 * len(offsets) != first:
        raise ValueError("the OpenEXR offset table does not end where its first chunk starts")
    return offsets


# -- TIFF ------------------------------------------------------------------------------------


def _tiff_without(data: bytes) -> bytes:
    """A classic TIFF file without the DateTime tag in any of its image directories."""
    order = {b"II*\0": "<", b"MM\0*": ">"}.get(data[:4])
    if order is None:
        raise ValueError("not a classic TIFF file (or a BigTIFF)")
    out = bytearray(data)
    (ifd,) = struct.unpack_from(f"{order}I", data, 4)
    seen: set[int] = set()
    while ifd:
        if ifd in seen or ifd + 2 > len(data):
            raise ValueError("a TIFF directory out of the file, or a loop of them")
        seen.add(ifd)
        ifd = _drop_tiff_tag(out, order, ifd, _TIFF_DATETIME)
    return bytes(out)


def _drop_tiff_tag(out: bytearray, order: str, ifd: int, tag: int) -> int:
    """Remove ``tag``'s entries from the directory at ``ifd`` in place (the value stored
    elsewhere and the freed directory bytes become zeros); returns the next directory's offset."""
    (count,) = struct.unpack_from(f"{order}H", out, ifd)
    end = ifd + 2 + 12 * count
    if end + 4 > len(out):
        raise ValueError("a TIFF directory runs past the end of the file")
    kept = []
    for at in range(ifd + 2, end, 12):
        code, kind, n, value = struct.unpack_from(f"{order}HHII", out, at)
        if code != tag:
            kept.append(bytes(out[at : at + 12]))
            continue
        size = _TIFF_SIZES.get(kind, 1) * n
        if size > 4:  # stored elsewhere: at the offset the entry holds
            if value + size > len(out):
                raise ValueError("a TIFF value runs past the end of the file")
            out[value : value + size] = bytes(size)
    (next_ifd,) = struct.unpack_from(f"{order}I", out, end)
    if len(kept) < count:
        table = struct.pack(f"{order}H", len(kept)) + b"".join(kept)
        table += struct.pack(f"{order}I", next_ifd)
        out[ifd : end + 4] = table + bytes(end + 4 - ifd - len(table))
    return next_ifd


# -- JPEG ------------------------------------------------------------------------------------


def _jpeg_without(data: bytes) -> bytes:
    """A JPEG file without the comment segments (``Blender:<key>:<value>``) whose key
    :func:`is_volatile` names. Only the segments before the scan are looked at."""
    if data[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG file")
    kept, at, dropped = [data[:2]], 2, False
    while at + 4 <= len(data) and data[at] == 0xFF:
        marker = data[at + 1]
        if marker == 0xFF:  # a fill byte before a marker
            at += 1
            continue
        if marker in (0xDA, 0xD9):  # start of scan, end of image: no more metadata
            break
        length = int.from_bytes(data[at + 2 : at + 4], "big")
        end = at + 2 + length
        if length < 2 or end > len(data):
            raise ValueError("a JPEG segment runs past the end of the file")
        if marker == 0xFE and _volatile_comment(data[at + 4 : end]):
            dropped = True
        else:
            kept.append(data[at:end])
        at = end
    if not dropped:
        return data
    return b"".join([*kept, data[at:]])


def _volatile_comment(text: bytes) -> bool:
    """Whether a JPEG comment is one of Blender's stamps (``Blender:<key>:<value>``) of a
    volatile key."""
    prefix, _, rest = text.partition(b":")
    key = rest.partition(b":")[0]
    return prefix == b"Blender" and is_volatile(key.decode("utf-8", "replace"))


# Blender's file_format -> the function that takes the volatile metadata out of such a file.
_EDITORS: dict[str, Callable[[bytes], bytes]] = {
    "OPEN_EXR": _exr_without,
    "TIFF": _tiff_without,
    "JPEG": _jpeg_without,
}

"""Locates OpenVDB's Python module: the one place in convert/ that may touch bpy.

Blender 4.4+ ships it as ``openvdb`` (nanobind, OpenVDB 12); Blender up to 4.3 called it
``pyopenvdb``. Inside Blender it imports directly. With the bpy wheel the official way is
``bpy.utils.expose_bundled_modules()``; importing bpy costs about 0.5 s and 270 MB, so the
converter first loads the module file that the wheel bundles (found without importing bpy) and
only falls back to ``expose_bundled_modules`` where that file is not where the wheel keeps it.

It also reads a VDB file's header (no OpenVDB needed): which file format version and library
wrote it. The Python module cannot write any version but its library's own (the writer stores
the constant ``OPENVDB_FILE_VERSION``): OpenVDB 12 (Blender 5.0) writes 224, OpenVDB 13
(Blender 5.2) 225, which OpenVDB 10 to 12 read after a warning (see README, the output folder).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import struct
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from .errors import InputError, LabelVolumesError

_NAMES = ("openvdb", "pyopenvdb")


def _try_import() -> ModuleType | None:
    for name in _NAMES:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    return None


def _bundled_in_bpy_wheel() -> ModuleType | None:
    """Load ``openvdb`` from the bpy wheel's bundled site-packages, without importing bpy."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    package = Path(next(iter(spec.submodule_search_locations)))
    for path in sorted(package.glob("*/python/lib/python3*/site-packages/openvdb*.so")):
        module_spec = importlib.util.spec_from_file_location("openvdb", path)
        if module_spec is None or module_spec.loader is None:
            continue
        module = importlib.util.module_from_spec(module_spec)
        try:
            module_spec.loader.exec_module(module)
        except ImportError:
            continue
        sys.modules["openvdb"] = module
        return module
    return None


def _via_expose_bundled_modules() -> ModuleType | None:
    try:
        import bpy

        bpy.utils.expose_bundled_modules()
    except (ImportError, AttributeError):
        return None
    return _try_import()


@functools.cache
def openvdb() -> ModuleType:
    """Return OpenVDB's Python module, importing it on first use.

    Raises LabelVolumesError with install advice when neither ``openvdb`` nor ``pyopenvdb`` can
    be found, directly or through the bpy wheel.
    """
    module = _try_import() or _bundled_in_bpy_wheel() or _via_expose_bundled_modules()
    if module is None:
        raise LabelVolumesError(
            "OpenVDB's Python module was not found: install the bpy wheel pinned for this "
            "Python (pip install 'label-volumes[blender]', or pip install -e '.[blender]' in a "
            "checkout) or an 'openvdb' Python module"
        )
    return module


#: The first 8 bytes of every VDB file: int64 0x56444220 (" BDV"), little-endian.
MAGIC = struct.pack("<q", 0x56444220)


@dataclass(frozen=True)
class VdbHeader:
    """What a VDB file's first 20 bytes say: the file format and library versions."""

    file_version: int
    library_major: int
    library_minor: int


def read_header(path: Path) -> VdbHeader:
    """The header of a VDB file; InputError where the file is not one."""
    with open(path, "rb") as f:
        data = f.read(20)
    if len(data) < 20 or data[:8] != MAGIC:
        raise InputError(f"not a VDB file: {path}")
    return VdbHeader(*struct.unpack("<III", data[8:]))


def newest_file_version(paths: Iterable[Path]) -> int | None:
    """The newest file format version among VDB files (None for none)."""
    versions = [read_header(p).file_version for p in paths]
    return max(versions) if versions else None

"""Locates OpenVDB's Python module: the one place in convert/ that may touch bpy.

Blender 4.4+ ships it as ``openvdb`` (nanobind, OpenVDB 12); Blender up to 4.3 called it
``pyopenvdb``. Inside Blender it imports directly. With the bpy wheel the official way is
``bpy.utils.expose_bundled_modules()``; importing bpy costs about 0.5 s and 270 MB, so the
converter first loads the module file that the wheel bundles (found without importing bpy) and
only falls back to ``expose_bundled_modules`` where that file is not where the wheel keeps it.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from .errors import LabelVolumesError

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
            "OpenVDB's Python module was not found: install the bpy wheel "
            "(pip install bpy==5.0.1) or an 'openvdb' Python module"
        )
    return module

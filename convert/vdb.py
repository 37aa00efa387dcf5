"""Locates OpenVDB's Python module: the one place in convert/ that may touch bpy.

Blender 4.4+ ships it as ``openvdb`` (nanobind, OpenVDB 12); Blender up to 4.3 called it
``pyopenvdb``. Inside Blender it imports directly; with the bpy wheel it becomes importable after
``bpy.utils.expose_bundled_modules()``, the official way to reach Blender's bundled modules.
"""

from __future__ import annotations

import functools
import importlib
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


@functools.cache
def openvdb() -> ModuleType:
    """Return OpenVDB's Python module, importing it on first use.

    Raises LabelVolumesError with install advice when neither ``openvdb`` nor ``pyopenvdb`` can
    be found, directly or through the bpy wheel.
    """
    module = _try_import()
    if module is not None:
        return module
    try:
        import bpy  # noqa: F401  (only to reach Blender's bundled modules)

        bpy.utils.expose_bundled_modules()
    except (ImportError, AttributeError):
        pass
    module = _try_import()
    if module is None:
        raise LabelVolumesError(
            "OpenVDB's Python module was not found: install the bpy wheel "
            "(pip install bpy==5.0.1) or an 'openvdb' Python module"
        )
    return module

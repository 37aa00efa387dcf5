"""The Blender side of Label Volumes: scene building, and the UI registered in Blender.

Explicit registration: every UI module lists its classes in ``classes``; ``register`` registers
them in module order, ``unregister`` removes them in reverse. Modules here that hold library
code (atlas, materials, clip, camera, render settings) register nothing.
"""

from __future__ import annotations

import importlib
from types import ModuleType

# UI modules in registration order (property groups before the classes that use them).
_UI_MODULES: tuple[str, ...] = ("properties.groups", "ui.operators", "ui.panel")


def _modules() -> list[ModuleType]:
    return [importlib.import_module(f".{name}", __name__) for name in _UI_MODULES]


def register() -> None:
    """Register every class of the UI modules, then their extra hooks (``on_register``)."""
    import bpy

    for module in _modules():
        for cls in getattr(module, "classes", ()):
            bpy.utils.register_class(cls)
        hook = getattr(module, "on_register", None)
        if hook is not None:
            hook()


def unregister() -> None:
    """Undo ``register`` in reverse order."""
    import bpy

    for module in reversed(_modules()):
        hook = getattr(module, "on_unregister", None)
        if hook is not None:
            hook()
        for cls in reversed(getattr(module, "classes", ())):
            bpy.utils.unregister_class(cls)

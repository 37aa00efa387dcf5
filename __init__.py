"""Label Volumes: segmented 3D label fields as per-structure OpenVDB volumes in Blender.

The repository root is both the Python package ``label_volumes`` and the Blender extension
(Blender imports it as ``bl_ext.<repo>.label_volumes``). Importing it does not import bpy: the
converter and the command line work without Blender; ``register``/``unregister`` load the add-on.
"""

from .convert import __version__

__all__ = ["__version__", "register", "unregister"]


def register() -> None:
    """Register the Blender add-on (called by Blender)."""
    from .addon import register as _register

    _register()


def unregister() -> None:
    """Unregister the Blender add-on (called by Blender)."""
    from .addon import unregister as _unregister

    _unregister()

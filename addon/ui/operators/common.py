"""What every operator module shares: option sets, error handling and small context helpers.

Operators are thin: they read their properties, call a plain library function and turn a
domain error into ``self.report({'ERROR'}, message)`` + ``{'CANCELLED'}`` (:class:`Guarded`);
called from a script that surfaces as ``RuntimeError: Error: message``.
"""

import tempfile
from pathlib import Path
from typing import Any

import bpy

from ....convert.errors import InputError, LabelVolumesError, RenderError
from ...properties import groups as props
from ...scene import atlas as atlas_mod

UNDOABLE = {"REGISTER", "UNDO"}  # operators that change data
REGISTER_ONLY = {"REGISTER"}  # renders and exports: nothing in the .blend to undo
ERRORS = (LabelVolumesError, RenderError, ValueError, OSError)


def abspath(path: str, what: str) -> Path:
    """A path from a property as an absolute path; `//` needs a saved .blend."""
    if not path:
        raise InputError(f"no {what} given")
    if path.startswith("//") and not bpy.data.filepath:
        raise InputError(
            f"the {what} {path!r} is relative to the .blend, which is not saved yet: "
            "save the file or choose an absolute path"
        )
    return Path(bpy.path.abspath(path)).expanduser()


def render_output_path(path: str) -> tuple[Path, str]:
    """The file a render goes to, and a note for the report ("" when it is the path given).

    A path relative to the .blend (``//label_volumes.png``, the panel's default) in a file not
    saved yet goes to the temp folder instead, and the note says so.
    """
    if not path:
        raise InputError("no render output path given")
    if path.startswith("//") and not bpy.data.filepath:
        out = Path(tempfile.gettempdir(), *Path(path[2:]).parts)
        return out, " (the .blend is not saved yet, so the temp folder stands in for '//')"
    return Path(bpy.path.abspath(path)).expanduser(), ""


def root_or_error(context: Any) -> Any:
    """The panel's atlas root, or InputError when no atlas is loaded."""
    root = props.active_root(context)
    if root is None:
        raise InputError("no atlas loaded: import a label field or load an atlas folder first")
    return root


def bounds(root: Any) -> tuple[list[float], list[float]]:
    """The atlas's bounds in atlas mm (from its manifest)."""
    return atlas_mod.atlas_from_root(root).bounds_mm()


def show_camera(context: Any) -> None:
    """Look through the scene camera where the operator runs in a 3D viewport."""
    space = getattr(context, "space_data", None)
    if space is not None and getattr(space, "type", "") == "VIEW_3D" and space.region_3d:
        space.region_3d.view_perspective = "CAMERA"


class Guarded:
    """``execute`` runs ``run`` and reports domain errors instead of raising them."""

    def run(self, context: Any) -> set[str]:  # pragma: no cover - overridden
        raise NotImplementedError

    def execute(self, context: Any) -> set[str]:
        """Run the operator; a domain error becomes an ERROR report and CANCELLED."""
        try:
            return self.run(context)
        except ERRORS as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}


class NeedsAtlas:
    """Operators that need a loaded atlas are greyed out without one."""

    @classmethod
    def poll(cls, context: Any) -> bool:
        """Whether the panel has an atlas to work on."""
        return props.active_root(context) is not None

"""Operators: thin, scriptable wrappers that read properties and call the library functions.

Every operator turns domain errors (bad input, missing folders, failed renders) into
``self.report({'ERROR'}, message)`` and returns ``{'CANCELLED'}`` (see
:mod:`.common`); called from a script that surfaces as ``RuntimeError: Error:
message``. Operators that change data have ``UNDO``. They live in one module per topic; this
module lists them all, in registration order, for :func:`label_volumes.addon.register`.
"""

from . import edit as operators_edit
from . import load as operators_import
from . import points as operators_points
from . import render as operators_render
from . import surfaces as operators_surfaces
from . import view as operators_view
from .load import ConversionJob, after_load

__all__ = ["ConversionJob", "after_load", "classes"]

classes = (
    *operators_import.classes,
    *operators_edit.classes,
    *operators_view.classes,
    *operators_render.classes,
    *operators_surfaces.classes,
    *operators_points.classes,
)

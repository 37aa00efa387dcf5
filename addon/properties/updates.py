"""Property updates and the objects they write: suspended while the settings are filled in from
the objects (so that filling in writes nothing back), and the one way an update writes a look.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from typing import Any

from ..scene.look import set_structure_look

__all__ = ["set_look", "set_look_of_all", "suspended", "updates_suspended"]

_suspended = 0  # > 0 while settings are filled in from the objects: updates do nothing


@contextlib.contextmanager
def updates_suspended() -> Iterator[None]:
    """Within this block, property updates do not write to objects or materials."""
    global _suspended
    _suspended += 1
    try:
        yield
    finally:
        _suspended -= 1


def suspended() -> bool:
    """Whether property updates are suspended now."""
    return _suspended > 0


def set_look(item: Any, **look: Any) -> None:
    """Write look values to a structure list item's object (nothing when the object is gone
    or updates are suspended); see :func:`..scene.look.set_structure_look`."""
    obj = item.object
    if obj is not None and not _suspended:
        set_structure_look(obj, **look)


def set_look_of_all(items: Iterable[Any], **look: Any) -> None:
    """:func:`set_look` on every item (an atlas-wide setting changed)."""
    if _suspended:
        return
    for item in items:
        set_look(item, **look)

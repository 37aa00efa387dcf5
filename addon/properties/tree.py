"""The structure list as a tree (hierarchical atlases: BrainGlobe): its rows, collapsing and
acting on a subtree.

A list item is a structure (with its object) or a group (a parent in the hierarchy without
voxels, no object); ``id_path`` holds the labels from the root down to the item, so the
subtree of a label is the items whose path holds it. Labels above 2**31 - 1 do not fit an
IntProperty and are stored wrapped to int32 (:func:`item_label` reads them back).
"""

from __future__ import annotations

from typing import Any

from ...convert.manifest import Manifest
from ..scene import objects


def item_label(item: Any) -> int:
    """An item's label as the atlas stores it (0 .. 2**32 - 1)."""
    return int(item.label) & 0xFFFFFFFF


def item_path(item: Any) -> list[int]:
    """The labels from the hierarchy's root down to the item (its own last)."""
    return [int(v) for v in item.id_path.split(",") if v] or [item_label(item)]


def subtree_items(items: list[Any], label: int) -> list[Any]:
    """Those of ``items`` that are ``label`` or lie below it."""
    return [item for item in items if label in item_path(item)]


def hidden_by_collapse(items: Any) -> set[int]:
    """Indices of the items below a collapsed item (not ``expanded``)."""
    collapsed = {item_label(item) for item in items if item.has_children and not item.expanded}
    if not collapsed:
        return set()
    return {n for n, item in enumerate(items) if collapsed & set(item_path(item)[:-1])}


def fill_items(collection: Any, objects: dict[int, Any], manifest: Manifest | None) -> None:
    """Fill the structure list: the hierarchy depth first where the atlas has groups, else its
    structures in manifest order; structures whose object is gone are left out."""
    from ...convert.tables.hierarchy import tree_rows

    collection.clear()
    if manifest is None or not manifest.groups:
        order = [s.label for s in manifest.structures] if manifest is not None else sorted(objects)
        paths = {s.label: s.id_path for s in manifest.structures} if manifest else {}
        for label in order:
            if label in objects:
                _add(collection, label, objects[label], paths.get(label))
        return
    paths = {s.label: s.id_path for s in manifest.structures}
    paths.update({g.label: g.id_path for g in manifest.groups})
    for row in tree_rows(manifest):
        obj = objects.get(row.label)
        if obj is None and not row.is_group:
            continue
        item = _add(collection, row.label, obj, paths.get(row.label), row.name)
        item.depth, item.is_group = row.depth, row.is_group
        item.has_children, item.acronym = row.has_children, row.acronym or ""


def _add(collection: Any, label: int, obj: Any, path: list[int] | None, name: str = "") -> Any:
    item = collection.add()
    item.label = label if label < 2**31 else label - 2**32
    item.id_path = ",".join(str(v) for v in path or [label])
    if obj is None:
        item.name = name
    else:
        item.name = str(obj.get(objects.NAME_PROP, obj.name))
        item.object = obj  # colour, opacity, visible and clipped are read from it
    return item

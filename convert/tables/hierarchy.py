"""The structure tree of a converted atlas (BrainGlobe's hierarchy), from its manifest alone.

Every structure and group of schema 3 has a ``parent`` and an ``id_path`` (root first, own label
last); a flat atlas (a plain label field) is a forest of single structures. Used by the
selectors (``'Isocortex/**'``: a structure and everything below it, by acronym or name) and by
the panel's tree; no bpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from fnmatch import fnmatchcase

from ..manifest import Manifest

__all__ = [
    "SUBTREE",
    "TreeRow",
    "matching_labels",
    "structures_selected",
    "subtree_structures",
    "tree_rows",
]

#: The selector suffix meaning "and everything below".
SUBTREE = "/**"


@dataclass(frozen=True)
class TreeRow:
    """One line of the tree: a structure (with voxels) or a group (without), and its depth."""

    label: int
    name: str
    acronym: str | None
    depth: int
    is_group: bool
    has_children: bool
    parent: int | None


def _nodes(manifest: Manifest) -> dict[int, tuple[str, str | None, int | None, bool]]:
    """label -> (name, acronym, parent, is_group), parents outside the atlas dropped."""
    nodes = {s.label: (s.name, s.acronym, s.parent, False) for s in manifest.structures}
    for g in manifest.groups:
        nodes.setdefault(g.label, (g.name, g.acronym, g.parent, True))
    return {
        label: (name, acronym, parent if parent in nodes else None, group)
        for label, (name, acronym, parent, group) in nodes.items()
    }


def tree_rows(manifest: Manifest) -> list[TreeRow]:
    """The tree depth first, children in name order; groups without any structure below
    them are left out."""
    nodes = _nodes(manifest)
    children: dict[int | None, list[int]] = {}
    for label, (_, _, parent, _) in nodes.items():
        children.setdefault(parent, []).append(label)
    for kids in children.values():
        kids.sort(key=lambda v: (nodes[v][0].lower(), v))
    rows: list[TreeRow] = []

    def has_structures(label: int) -> bool:
        return not nodes[label][3] or any(has_structures(c) for c in children.get(label, []))

    stack: list[tuple[int, int]] = [(v, 0) for v in reversed(children.get(None, []))]
    while stack:
        label, depth = stack.pop()
        if not has_structures(label):
            continue
        name, acronym, parent, group = nodes[label]
        kids = [c for c in children.get(label, []) if has_structures(c)]
        rows.append(TreeRow(label, name, acronym, depth, group, bool(kids), parent))
        stack.extend((c, depth + 1) for c in reversed(kids))
    return rows


def matching_labels(manifest: Manifest, pattern: str) -> set[int]:
    """Labels of the structures and groups whose label, acronym or name matches ``pattern``
    (case-insensitive; ``*``, ``?`` and ``[`` make it a glob)."""
    pattern = pattern.strip()
    if pattern.isdigit():
        return {int(pattern)} & set(_nodes(manifest))
    lowered = pattern.lower()
    found = set()
    for label, (name, acronym, _, _) in _nodes(manifest).items():
        for text in (name, acronym):
            if text is not None and fnmatchcase(text.lower(), lowered):
                found.add(label)
    return found


def subtree_structures(manifest: Manifest, roots: set[int]) -> list[int]:
    """Labels of the structures (with voxels) that are one of ``roots`` or lie below one."""
    out = []
    for s in manifest.structures:
        path = s.id_path or [s.label]
        if s.label in roots or any(v in roots for v in path):
            out.append(s.label)
    return out


def structures_selected(manifest: Manifest, selector: str) -> list[int] | None:
    """The structure labels a ``NAME/**`` selector picks, or None for another kind."""
    selector = selector.strip()
    if not selector.endswith(SUBTREE):
        return None
    return subtree_structures(manifest, matching_labels(manifest, selector[: -len(SUBTREE)]))

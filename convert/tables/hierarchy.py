"""The structure tree of a converted atlas (BrainGlobe's hierarchy), from its manifest alone.

Every structure and group of schema 3 has a ``parent`` and an ``id_path`` (root first, own label
last); a flat atlas (a plain label field) is a forest of single structures. Used by the
selectors (:func:`structures_selected`: ``'Isocortex/**'`` a structure and everything below it,
``'Isocortex/*'`` its children, ``grey`` a group's subtree; by label, acronym or name) and by
the panel's tree; no bpy.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from fnmatch import fnmatchcase

from ..manifest import Manifest

__all__ = [
    "CHILDREN",
    "SUBTREE",
    "TreeRow",
    "did_you_mean",
    "matching_labels",
    "structures_selected",
    "subtree_structures",
    "tree_rows",
]

#: The selector suffix meaning "and everything below".
SUBTREE = "/**"
#: The selector suffix meaning "its direct children".
CHILDREN = "/*"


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


def structures_selected(manifest: Manifest, selector: str) -> list[int]:
    """The labels of the structures (with voxels) a selector picks, in manifest order.

    ``NAME`` (a label, an acronym, a name or a glob of them; case-insensitive) picks the
    structures it matches, and for each group it matches (a parent without voxels of its own:
    ``grey``) that group's subtree, as ``grey/**`` does. ``NAME/**`` picks what NAME matches
    and everything below. ``NAME/*`` picks the direct children of what NAME matches, a child
    group again standing for its subtree; where NAME matches nothing, the whole selector is a
    plain glob (``VISp2/*`` finds the acronym ``VISp2/3``).
    """
    selector = selector.strip()
    if selector.endswith(SUBTREE):
        return subtree_structures(manifest, matching_labels(manifest, selector[: -len(SUBTREE)]))
    nodes = _nodes(manifest)
    if selector.endswith(CHILDREN):
        heads = matching_labels(manifest, selector[: -len(CHILDREN)])
        if heads:
            children = {v for v, (_, _, parent, _) in nodes.items() if parent in heads}
            return _standing_for(manifest, nodes, children)
    return _standing_for(manifest, nodes, matching_labels(manifest, selector))


def _standing_for(manifest: Manifest, nodes: dict, labels: set[int]) -> list[int]:
    """The structures among ``labels``, and those below each group among them."""
    groups = {v for v in labels if nodes[v][3]}
    return [
        s.label
        for s in manifest.structures
        if s.label in labels or any(v in groups for v in s.id_path or ())
    ]


def did_you_mean(manifest: Manifest, selector: str) -> str:
    """``"; did you mean 'A', 'B' or 'C'?"``: up to three names or acronyms of the atlas
    close to the selector's NAME (difflib's similarity, at least 0.6, case-insensitive; the
    closest first), then those holding NAME (of 3 characters or more, not a glob: ``cortex``
    finds ``left_cerebral_cortex``), where NAME matches no structure or group; else ``""``."""
    name = selector.strip()
    for suffix in (SUBTREE, CHILDREN):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    if name.isdigit() or matching_labels(manifest, name):
        return ""
    spellings: dict[str, str] = {}  # lowered -> as the atlas writes it
    for row in tree_rows(manifest):  # groups with nothing below them are no help
        for text in (row.name, row.acronym):
            if text:
                spellings.setdefault(text.lower(), text)
    query = name.lower()
    close = difflib.get_close_matches(query, list(spellings), 3)
    if len(query) >= 3 and not any(c in query for c in "*?["):
        close += [t for t in spellings if query in t and t not in close]
    if not close:
        return ""
    quoted = [repr(spellings[t]) for t in close[:3]]
    either = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
    return f"; did you mean {either}?"

"""Small helpers to build node trees from readable specs, and to snapshot them for tests.

Sockets are named by identifier (``"Value_001"``, ``"A_Float"``), by display name (the first
*enabled* socket with that name, so ``"A"`` on a float Mix node is its float input) or by index.
Only ``bpy.data`` objects are touched: no operators, no context.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

SocketKey = str | int

# Node properties worth recording in a snapshot when a node has them.
_SNAPSHOT_PROPS = (
    "operation",
    "data_type",
    "blend_type",
    "clamp_factor",
    "use_clamp",
    "attribute_type",
    "attribute_name",
    "object",
    "node_tree",
    "target",
    "label",
)


def _socket(sockets: Any, key: SocketKey, node: Any, kind: str) -> Any:
    """The socket of ``sockets`` named by ``key`` (identifier, enabled name, or index)."""
    if isinstance(key, int):
        return sockets[key]
    for s in sockets:
        if s.identifier == key:
            return s
    for s in sockets:
        if s.name == key and s.enabled:
            return s
    for s in sockets:
        if s.name == key:
            return s
    names = [s.identifier for s in sockets]
    raise KeyError(f"node {node.name!r} has no {kind} socket {key!r} (has {names})")


def input_socket(node: Any, key: SocketKey) -> Any:
    """The input socket of ``node`` named by identifier, enabled name or index."""
    return _socket(node.inputs, key, node, "input")


def output_socket(node: Any, key: SocketKey) -> Any:
    """The output socket of ``node`` named by identifier, enabled name or index."""
    return _socket(node.outputs, key, node, "output")


def add_node(
    tree: Any,
    node_type: str,
    name: str,
    location: tuple[float, float] = (0.0, 0.0),
    *,
    inputs: Mapping[SocketKey, Any] | None = None,
    outputs: Mapping[SocketKey, Any] | None = None,
    **props: Any,
) -> Any:
    """Create a node (or reuse the one called ``name``) and set its properties and defaults.

    ``props`` are node attributes (``operation="MULTIPLY"``, ``attribute_name="density"``);
    they are set before the socket defaults because some (``data_type``) change which sockets
    are enabled. ``inputs``/``outputs`` map socket keys to default values (outputs are for
    Value/RGB nodes, whose value lives on the output socket).
    """
    node = tree.nodes.get(name)
    if node is None or node.bl_idname != node_type:
        if node is not None:
            tree.nodes.remove(node)
        node = tree.nodes.new(node_type)
        node.name = name
    node.label = props.pop("label", node.label)
    node.location = location
    for attr, value in props.items():
        setattr(node, attr, value)
    for key, value in (inputs or {}).items():
        input_socket(node, key).default_value = value
    for key, value in (outputs or {}).items():
        output_socket(node, key).default_value = value
    return node


def math_node(
    tree: Any, name: str, operation: str, location: tuple[float, float], **inputs: Any
) -> Any:
    """A Math node doing ``operation`` (``"MULTIPLY"``), its inputs' defaults by socket name
    (``Value=1.0``, ``Value_001=4.0``)."""
    return add_node(
        tree, "ShaderNodeMath", name, location, operation=operation, inputs=inputs or None
    )


def attribute_node(
    tree: Any, name: str, attribute: str, location: tuple[float, float], kind: str = "OBJECT"
) -> Any:
    """An Attribute node reading ``attribute``: an object's custom property (``"OBJECT"``) or
    a grid of the volume (``"GEOMETRY"``)."""
    return add_node(
        tree, "ShaderNodeAttribute", name, location, attribute_type=kind, attribute_name=attribute
    )


def link(tree: Any, a: Any, out: SocketKey, b: Any, inp: SocketKey) -> Any:
    """Link output ``out`` of node ``a`` to input ``inp`` of node ``b``; returns the link."""
    return tree.links.new(output_socket(a, out), input_socket(b, inp))


def link_all(tree: Any, links: Iterable[tuple[Any, SocketKey, Any, SocketKey]]) -> None:
    """Create every ``(a, out, b, inp)`` link of ``links``."""
    for a, out, b, inp in links:
        link(tree, a, out, b, inp)


def clear(tree: Any) -> None:
    """Remove every node (and so every link) of ``tree``."""
    for node in list(tree.nodes):
        tree.nodes.remove(node)


def _plain(value: Any) -> Any:
    """A JSON-friendly, rounded copy of a socket or property value."""
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return round(value, 6) + 0.0
    if hasattr(value, "name") and hasattr(value, "bl_rna"):  # an ID (object, node group)
        return value.name
    try:
        return [_plain(v) for v in value]
    except TypeError:
        return str(value)


def _socket_default(socket: Any) -> Any:
    if not hasattr(socket, "default_value"):
        return None
    return _plain(socket.default_value)


def tree_snapshot(tree: Any) -> dict[str, Any]:
    """A sorted, JSON-friendly description of ``tree`` for structure snapshot tests.

    Records per node (by name) its type, key properties, the default values of its enabled
    unlinked inputs (and of Value/RGB outputs), and every link as ``"a:out -> b:in"`` using
    socket identifiers. Locations and UI state are left out.
    """
    nodes: dict[str, Any] = {}
    for node in sorted(tree.nodes, key=lambda n: n.name):
        entry: dict[str, Any] = {"type": node.bl_idname}
        for prop in _SNAPSHOT_PROPS:
            if prop == "label" and not node.label:
                continue
            if hasattr(node, prop):
                entry[prop] = _plain(getattr(node, prop))
        inputs = {
            s.identifier: _socket_default(s)
            for s in node.inputs
            if s.enabled and not s.is_linked and hasattr(s, "default_value")
        }
        if inputs:
            entry["inputs"] = inputs
        if node.bl_idname in {"ShaderNodeValue", "ShaderNodeRGB"}:
            entry["outputs"] = {s.identifier: _socket_default(s) for s in node.outputs}
        nodes[node.name] = entry
    links = sorted(
        f"{lk.from_node.name}:{lk.from_socket.identifier} -> "
        f"{lk.to_node.name}:{lk.to_socket.identifier}"
        for lk in tree.links
    )
    return {"nodes": nodes, "links": links}

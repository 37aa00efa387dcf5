"""The package's import graph, read from its source with ``ast`` (nothing is imported), and the
cycles in it; package_rules.py checks the layers and sizes on the same reading, and
tests/test_architecture.py runs both on the package and on small packages.

Imports: every ``import`` and ``from ... import`` anywhere in a module counts, inside functions and
methods too (a lazy import is still a dependency); only the body of an ``if TYPE_CHECKING:`` block
does not (its ``else`` does). Relative imports are resolved. ``from P import n`` counts as
importing the module ``P.n`` where that is a module, and the module ``P`` where ``P.n`` is not a
module or ``P`` is not already imported by then (``P`` is the importer itself or one of its
packages: ``from . import x`` is an import of ``x`` alone, ``from .a import b`` one of ``a`` and of
``a.b`` if that is a module). ``importlib.import_module`` calls are not read.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

# Folders of the repository that are not the package (and hold no __init__.py anyway).
NOT_PACKAGE = frozenset({"tests", "benchmarks", "data", "build", "dist", "wheels"})


# -- reading the package ---------------------------------------------------------------------


@dataclass
class Module:
    name: str  # dotted, e.g. label_volumes.addon.plan.jobs
    path: Path
    is_package: bool
    tree: ast.Module
    lines: int
    # imported module name -> line numbers
    imports: dict[str, list[int]] = field(default_factory=dict)

    def __repr__(self) -> str:  # short, for pytest's tracebacks
        return f"Module({self.name!r})"

    def rel(self, root: Path) -> str:
        return self.path.relative_to(root).as_posix()


def find_modules(package_dir: Path, package: str) -> dict[str, Path]:
    """Every module of the package: .py files in folders that have an __init__.py, from the top."""
    found: dict[str, Path] = {}

    def walk(folder: Path, dotted: str) -> None:
        for path in sorted(folder.iterdir()):
            if path.is_dir():
                if path.name.startswith((".", "__")) or (
                    folder == package_dir and path.name in NOT_PACKAGE
                ):
                    continue
                if (path / "__init__.py").is_file():
                    walk(path, f"{dotted}.{path.name}")
            elif path.suffix == ".py":
                found[dotted if path.stem == "__init__" else f"{dotted}.{path.stem}"] = path

    walk(package_dir, package)
    return found


def _is_type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``<anything>.TYPE_CHECKING`` (typing.TYPE_CHECKING)."""
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


def _import_nodes(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement, at any depth, outside ``if TYPE_CHECKING:`` bodies."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _resolve_from(module: Module, node: ast.ImportFrom) -> str:
    """The absolute name of the module in ``from <here> import ...``."""
    if node.level == 0:
        return node.module or ""
    parts = module.name.split(".")
    package = parts if module.is_package else parts[:-1]
    base = package[: len(package) - (node.level - 1)]
    if not base:  # beyond the top: keep it visible rather than guess
        base = ["<beyond-top>"]
    return ".".join([*base, node.module] if node.module else base)


def _known(name: str, modules: dict[str, Path]) -> str:
    """An internal name cut to the longest prefix that is a module; an external one to its top."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        if ".".join(parts[:end]) in modules:
            return ".".join(parts[:end])
    return parts[0]


def imports_of(module: Module, modules: dict[str, Path]) -> dict[str, list[int]]:
    imports: dict[str, list[int]] = {}

    def add(name: str, line: int) -> None:
        lines = imports.setdefault(_known(name, modules), [])
        if line not in lines:
            lines.append(line)

    for node in _import_nodes(module.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
            continue
        source = _resolve_from(module, node)
        # `source` is already imported when it is the importer or one of its packages.
        already = module.name == source or module.name.startswith(source + ".")
        for alias in node.names:
            submodule = f"{source}.{alias.name}"
            if submodule in modules:
                add(submodule, node.lineno)
                if not already:
                    add(source, node.lineno)
            else:
                add(source, node.lineno)
    imports.pop(module.name, None)  # a module naming itself (from its own __init__) is no edge
    return imports


def read_package(package_dir: Path, package: str) -> dict[str, Module]:
    """The package's modules with their imports."""
    paths = find_modules(package_dir, package)
    modules: dict[str, Module] = {}
    for name, path in paths.items():
        text = path.read_text(encoding="utf-8")
        modules[name] = Module(
            name=name,
            path=path,
            is_package=path.name == "__init__.py",
            tree=ast.parse(text, filename=str(path)),
            lines=len(text.splitlines()),
        )
    for module in modules.values():
        module.imports = imports_of(module, paths)
    return modules


def where(module: Module, imported: str, root: Path) -> str:
    """Where ``module`` imports ``imported``: its path and the line numbers, for a message."""
    lines = ", ".join(str(line) for line in sorted(set(module.imports[imported])))
    return f"{module.rel(root)}:{lines}"


# -- import cycles ---------------------------------------------------------------------------


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(sorted(component))
    return components


def _a_cycle(graph: dict[str, set[str]], members: list[str]) -> list[str]:
    """One shortest cycle through the first member, inside its component (breadth first)."""
    inside = set(members)
    start = members[0]
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & inside):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), start]
                if child not in came_from:
                    came_from[child] = node
                    following.append(child)
        frontier = following
    return [start, start]


def check_cycles(modules: dict[str, Module], root: Path) -> list[str]:
    graph = {name: {i for i in m.imports if i in modules} for name, m in modules.items()}
    violations = []
    for members in _strongly_connected(graph):
        if len(members) == 1 and members[0] not in graph[members[0]]:
            continue
        cycle = _a_cycle(graph, members)
        steps = " -> ".join(
            f"{importer} ({where(modules[importer], imported, root)})"
            for importer, imported in pairwise(cycle)
        )
        violations.append(
            f"cycle of {len(members)} modules [{', '.join(members)}], "
            f"for example: {steps} -> {cycle[-1]}"
        )
    return violations

"""The package's architecture, read from its source with ``ast`` (nothing is imported).

Imports: every ``import`` and ``from ... import`` anywhere in a module counts, inside functions and
methods too (a lazy import is still a dependency); only the body of an ``if TYPE_CHECKING:`` block
does not (its ``else`` does). Relative imports are resolved. ``from P import n`` counts as
importing the module ``P.n`` where that is a module, and the module ``P`` where ``P.n`` is not a
module or ``P`` is not already imported by then (``P`` is the importer itself or one of its
packages: ``from . import x`` is an import of ``x`` alone, ``from .a import b`` one of ``a`` and of
``a.b`` if that is a module). ``importlib.import_module`` calls are not read.

Rules, the layers from top to bottom:

- ``label_volumes`` (its ``__init__``), ``__main__``, ``cli`` and ``api``: anything;
- ``label_volumes.addon`` (its ``__init__``, which registers the UI): the add-on and convert;
- ``addon.ui`` > ``addon.render`` > ``addon.properties`` > ``addon.scene`` > ``addon.plan``: each
  imports only the layers below it, ``addon.compat`` and ``convert``;
- ``addon.compat``: nothing of ours; ``convert``: only convert (never the add-on or the cli);
- no import cycle among the modules; ``addon.plan`` imports no Blender module (bpy, mathutils...)
  at all; in ``convert`` only ``convert.vdb`` (the openvdb locator) imports one;
- sizes: modules of at most 400 lines, functions and methods of at most 80, at most 15 modules
  (``.py`` files, ``__init__.py`` included) in a folder, a docstring in every ``__init__.py``.

The same layers are import-linter contracts in pyproject.toml (``lint-imports``, make lint). The
checkers take the package's folder and name, so the last tests run them on small packages made in
a temporary folder, to show that each rule catches what it should.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import pytest

PACKAGE = "label_volumes"
PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the repository root is the package

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
MAX_MODULES_PER_FOLDER = 15

# The add-on's layers, top to bottom.
ADDON_LAYERS = ("ui", "render", "properties", "scene", "plan")
TOP_MODULES = ("__main__", "cli", "api")  # with the root package itself
# Blender's own modules (the bpy wheel's), none of which plan/ may import.
BLENDER_MODULES = frozenset(
    {
        "bpy", "bpy_extras", "bpy_types", "_bpy", "mathutils", "bmesh", "gpu", "gpu_extras",
        "bl_math", "blf", "bgl", "aud", "imbuf", "idprop", "freestyle", "_cycles",
    }
)  # fmt: skip
# The one convert module allowed to import bpy: it finds OpenVDB's module in the bpy wheel.
CONVERT_BPY_MODULES = frozenset({"convert.vdb"})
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


def _imports_of(module: Module, modules: dict[str, Path]) -> dict[str, list[int]]:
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
        module.imports = _imports_of(module, paths)
    return modules


def _where(module: Module, imported: str, root: Path) -> str:
    lines = ", ".join(str(line) for line in sorted(set(module.imports[imported])))
    return f"{module.rel(root)}:{lines}"


# -- the checks: each returns every violation as a line --------------------------------------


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
            f"{importer} ({_where(modules[importer], imported, root)})"
            for importer, imported in pairwise(cycle)
        )
        violations.append(
            f"cycle of {len(members)} modules [{', '.join(members)}], "
            f"for example: {steps} -> {cycle[-1]}"
        )
    return violations


def layer_of(name: str, package: str) -> str:
    """The layer a module is in: 'top', 'addon', 'addon.<layer>', 'compat', 'convert', or ''."""
    parts = name.split(".")
    if parts[0] != package:
        return "external"
    rest = parts[1:]
    if not rest or rest[0] in TOP_MODULES:
        return "top"
    if rest[0] == "convert":
        return "convert"
    if rest[0] == "addon":
        if len(rest) == 1:
            return "addon"
        if rest[1] == "compat":
            return "compat"
        if rest[1] in ADDON_LAYERS:
            return f"addon.{rest[1]}"
    return ""  # a module in no layer


def _allowed(importer: str, imported: str) -> bool:
    if imported == importer or importer == "top":
        return True
    if importer == "addon":
        return imported.startswith("addon.") or imported in ("compat", "convert")
    if importer.startswith("addon."):
        if imported in ("compat", "convert"):
            return True
        if imported.startswith("addon."):
            below = ADDON_LAYERS[ADDON_LAYERS.index(importer.removeprefix("addon.")) + 1 :]
            return imported.removeprefix("addon.") in below
        return False
    return False  # compat imports nothing of ours, convert only convert


def _may_import(importer: str) -> str:
    if importer == "compat":
        return "nothing of ours"
    if importer == "convert":
        return "only convert"
    if importer == "addon":
        return "the add-on's layers, compat and convert"
    below = ADDON_LAYERS[ADDON_LAYERS.index(importer.removeprefix("addon.")) + 1 :]
    return ", ".join([*(f"addon.{layer}" for layer in below), "addon.compat", "convert"])


def check_layers(modules: dict[str, Module], root: Path, package: str) -> list[str]:
    violations = []
    for name, module in sorted(modules.items()):
        layer = layer_of(name, package)
        if not layer:
            violations.append(
                f"{name} ({module.rel(root)}) is in no layer: put it in one of "
                f"{', '.join(ADDON_LAYERS)} or convert, or add it to the layers "
                "(tests/test_architecture.py and [tool.importlinter] in pyproject.toml)"
            )
            continue
        for imported in sorted(module.imports):
            if imported not in modules:
                continue
            target = layer_of(imported, package)
            if target and not _allowed(layer, target):
                violations.append(
                    f"{name} ({layer}) imports {imported} ({target}) at "
                    f"{_where(module, imported, root)}; {layer} may import {_may_import(layer)}"
                )
    return violations


def _blender_imports(module: Module) -> list[str]:
    return sorted(i for i in module.imports if i in BLENDER_MODULES)


def check_plan_without_blender(modules: dict[str, Module], root: Path, package: str) -> list[str]:
    return [
        f"{name} imports {imported} at {_where(module, imported, root)}; addon.plan imports no "
        "Blender module, not even inside a function (under `if TYPE_CHECKING:` only)"
        for name, module in sorted(modules.items())
        if layer_of(name, package) == "addon.plan"
        for imported in _blender_imports(module)
    ]


def check_convert_blender(modules: dict[str, Module], root: Path, package: str) -> list[str]:
    allowed = {f"{package}.{name}" for name in CONVERT_BPY_MODULES}
    return [
        f"{name} imports {imported} at {_where(module, imported, root)}; in convert only "
        f"{', '.join(sorted(allowed))} (the openvdb locator) imports bpy"
        for name, module in sorted(modules.items())
        if layer_of(name, package) == "convert" and name not in allowed
        for imported in _blender_imports(module)
    ]


def _functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, node) of every function and method, nested ones included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield f"{prefix}{node.name}", node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def check_sizes(modules: dict[str, Module], root: Path) -> list[str]:
    violations = []
    folders: dict[Path, list[Module]] = {}
    for _name, module in sorted(modules.items()):
        folders.setdefault(module.path.parent, []).append(module)
        if module.lines > MAX_MODULE_LINES:
            violations.append(
                f"{module.rel(root)}: {module.lines} lines (a module has at most "
                f"{MAX_MODULE_LINES})"
            )
        for qualname, node in _functions(module.tree):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES:
                violations.append(
                    f"{module.rel(root)}:{qualname}:{length} lines (line {node.lineno}; a "
                    f"function has at most {MAX_FUNCTION_LINES})"
                )
        if module.is_package and not ast.get_docstring(module.tree):
            violations.append(f"{module.rel(root)}: no docstring (every __init__.py has one)")
    for folder, members in sorted(folders.items()):
        if len(members) > MAX_MODULES_PER_FOLDER:
            shown = (folder.relative_to(root).as_posix() + "/").removeprefix("./")
            violations.append(
                f"{shown or './'}: {len(members)} modules (a folder has at most "
                f"{MAX_MODULES_PER_FOLDER}, __init__.py included): "
                + ", ".join(m.path.name for m in members)
            )
    return violations


def check_folders_are_packages(package_dir: Path) -> list[str]:
    """Python files in a folder of addon/ or convert/ without __init__.py escape every check."""
    violations = []
    for top in ("addon", "convert"):
        for folder in sorted(p for p in (package_dir / top).rglob("*") if p.is_dir()):
            if "__pycache__" in folder.parts or (folder / "__init__.py").is_file():
                continue
            if any(folder.glob("*.py")):
                violations.append(
                    f"{folder.relative_to(package_dir).as_posix()}/ holds Python files but no "
                    "__init__.py"
                )
    return violations


def _report(violations: list[str], what: str) -> str:
    return f"{len(violations)} {what}:\n" + "\n".join(f"  - {v}" for v in violations)


# -- the package -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def package() -> dict[str, Module]:
    modules = read_package(PACKAGE_DIR, PACKAGE)
    assert f"{PACKAGE}.convert" in modules and f"{PACKAGE}.addon" in modules
    return modules


def test_no_import_cycles(package):
    violations = check_cycles(package, PACKAGE_DIR)
    assert not violations, _report(violations, "import cycles among the package's modules")


def test_layers(package):
    violations = check_layers(package, PACKAGE_DIR, PACKAGE)
    assert not violations, _report(violations, "imports against the layers")


def test_plan_imports_no_blender_module(package):
    violations = check_plan_without_blender(package, PACKAGE_DIR, PACKAGE)
    assert not violations, _report(violations, "Blender imports in addon/plan")


def test_convert_imports_bpy_in_one_module_only(package):
    violations = check_convert_blender(package, PACKAGE_DIR, PACKAGE)
    assert not violations, _report(violations, "Blender imports in convert/ outside convert/vdb.py")


def test_sizes_and_docstrings(package):
    violations = check_sizes(package, PACKAGE_DIR) + check_folders_are_packages(PACKAGE_DIR)
    assert not violations, _report(
        violations, "modules, functions or folders too large, or docstrings missing"
    )


# -- the checkers themselves, on small packages ------------------------------------------------


def _make_package(root: Path, files: dict[str, str]) -> Path:
    """``files`` maps a path under the package folder to its text; __init__.py files are added."""
    package_dir = root / "pkg"
    for relative, text in files.items():
        path = package_dir / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    for folder in [package_dir, *(p for p in package_dir.rglob("*") if p.is_dir())]:
        init = folder / "__init__.py"
        if not init.exists():
            init.write_text('"""A package."""\n', encoding="utf-8")
    return package_dir


def test_checker_finds_a_cycle_through_a_lazy_import(tmp_path):
    package_dir = _make_package(
        tmp_path,
        {
            # a -> b -> c -> a: the last step inside a method, so only a full reading sees it
            "a.py": "from . import b\n",
            "b.py": "from .sub.c import value\n",
            "sub/c.py": "class C:\n    def m(self):\n        from ..a import thing\n\nvalue = 1\n",
            # d <-> e only under TYPE_CHECKING (in both spellings): not a cycle
            "d.py": "import typing\nif typing.TYPE_CHECKING:\n    from . import e\n",
            "e.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import d\n"
            "else:\n    import json\n",
            # a package's __init__ importing its own modules, which import their package: no cycle
            "f/__init__.py": '"""F."""\nfrom .g import x\n',
            "f/g.py": "from . import h\nfrom pkg.f import h as h2\nx = 1\n",
            "f/h.py": "",
        },
    )
    modules = read_package(package_dir, "pkg")
    assert modules["pkg.sub.c"].imports == {"pkg.a": [3]}
    assert modules["pkg.b"].imports == {"pkg.sub.c": [1]}
    assert modules["pkg.d"].imports == {"typing": [1]}
    assert modules["pkg.e"].imports == {"typing": [1], "json": [5]}
    assert modules["pkg.f"].imports == {"pkg.f.g": [2]}
    assert modules["pkg.f.g"].imports == {"pkg.f.h": [1, 2]}

    violations = check_cycles(modules, package_dir)
    assert violations == [
        "cycle of 3 modules [pkg.a, pkg.b, pkg.sub.c], for example: pkg.a (a.py:1) -> "
        "pkg.b (b.py:1) -> pkg.sub.c (sub/c.py:3) -> pkg.a"
    ]

    (package_dir / "sub" / "c.py").write_text("value = 1\n", encoding="utf-8")
    assert check_cycles(read_package(package_dir, "pkg"), package_dir) == []


def test_checker_resolves_from_imports():
    """``from . import x``, ``from .a import b``, ``from .. import name``, absolute imports."""
    names = ("p", "p.a", "p.a.c", "p.q", "p.q.r", "p.q.x", "p.q.a", "p.q.a.b")
    paths = {name: Path(name) for name in names}
    source = (
        "from . import x, not_a_module\n"
        "from .a import b, attribute\n"
        "from .. import __version__\n"
        "import p.a.c, numpy.linalg\n"
        "def f():\n    import bpy\n"
    )
    module = Module("p.q.r", Path("r.py"), False, ast.parse(source), 6)
    assert _imports_of(module, paths) == {
        "p.q.x": [1],  # the module x alone: its package p.q is the importer's own
        "p.q": [1],  # not_a_module is a name in p.q
        "p.q.a.b": [2],  # the module a.b, and a (whose __init__ runs first)
        "p.q.a": [2],
        "p": [3],  # __version__ is a name in p
        "p.a.c": [4],
        "numpy": [4],
        "bpy": [6],
    }


def test_checker_finds_layer_blender_and_size_violations(tmp_path):
    long_body = "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    package_dir = _make_package(
        tmp_path,
        {
            "addon/compat.py": "import re\n",
            "addon/plan/jobs.py": (
                "from typing import TYPE_CHECKING\n"
                "from ..scene import atlas\n"  # up a layer
                "from ...convert import core\n"  # allowed
                "from .. import compat\n"  # allowed
                "if TYPE_CHECKING:\n    import bpy\n"  # allowed
                "def f():\n    import mathutils\n"  # not even lazily
            ),
            "addon/scene/atlas.py": "import bpy\nfrom ..plan import jobs\nfrom ..ui import panel\n",
            "addon/ui/panel.py": "from .. import compat\nfrom ..render import settings\n",
            "addon/render/settings.py": "from ... import cli\n",
            "addon/extra.py": "",  # in no layer
            "convert/core.py": "from ..addon import compat\n",
            "convert/vdb.py": "def find():\n    import bpy\n",
            "convert/other.py": "import bpy.utils\n",
            "convert/long.py": f"class K:\n    def method(self):\n{long_body}",
            "cli.py": "from .addon.ui import panel\nfrom .convert import core\n",
        },
    )
    (package_dir / "addon" / "plan" / "__init__.py").write_text("# no docstring\n")
    for i in range(MAX_MODULES_PER_FOLDER):
        (package_dir / "convert" / f"m{i}.py").write_text("")
    (package_dir / "addon" / "loose").mkdir()
    (package_dir / "addon" / "loose" / "orphan.py").write_text("")
    modules = read_package(package_dir, "pkg")

    assert check_layers(modules, package_dir, "pkg") == [
        "pkg.addon.extra (addon/extra.py) is in no layer: put it in one of ui, render, "
        "properties, scene, plan or convert, or add it to the layers "
        "(tests/test_architecture.py and [tool.importlinter] in pyproject.toml)",
        # `from ..scene import atlas` imports the package scene (its __init__) and scene.atlas
        "pkg.addon.plan.jobs (addon.plan) imports pkg.addon.scene (addon.scene) at "
        "addon/plan/jobs.py:2; addon.plan may import addon.compat, convert",
        "pkg.addon.plan.jobs (addon.plan) imports pkg.addon.scene.atlas (addon.scene) at "
        "addon/plan/jobs.py:2; addon.plan may import addon.compat, convert",
        "pkg.addon.render.settings (addon.render) imports pkg.cli (top) at "
        "addon/render/settings.py:1; addon.render may import addon.properties, addon.scene, "
        "addon.plan, addon.compat, convert",
        "pkg.addon.scene.atlas (addon.scene) imports pkg.addon.ui (addon.ui) at "
        "addon/scene/atlas.py:3; addon.scene may import addon.plan, addon.compat, convert",
        "pkg.addon.scene.atlas (addon.scene) imports pkg.addon.ui.panel (addon.ui) at "
        "addon/scene/atlas.py:3; addon.scene may import addon.plan, addon.compat, convert",
        "pkg.convert.core (convert) imports pkg.addon (addon) at convert/core.py:1; "
        "convert may import only convert",
        "pkg.convert.core (convert) imports pkg.addon.compat (compat) at convert/core.py:1; "
        "convert may import only convert",
    ]
    assert check_plan_without_blender(modules, package_dir, "pkg") == [
        "pkg.addon.plan.jobs imports mathutils at addon/plan/jobs.py:8; addon.plan imports no "
        "Blender module, not even inside a function (under `if TYPE_CHECKING:` only)"
    ]
    assert check_convert_blender(modules, package_dir, "pkg") == [
        "pkg.convert.other imports bpy at convert/other.py:1; in convert only pkg.convert.vdb "
        "(the openvdb locator) imports bpy"
    ]
    sizes = check_sizes(modules, package_dir) + check_folders_are_packages(package_dir)
    assert sizes[:2] == [
        "addon/plan/__init__.py: no docstring (every __init__.py has one)",
        f"convert/long.py:K.method:{MAX_FUNCTION_LINES + 1} lines (line 2; a function has at "
        f"most {MAX_FUNCTION_LINES})",
    ]
    assert sizes[2].startswith(
        f"convert/: {MAX_MODULES_PER_FOLDER + 5} modules (a folder has at most "
        f"{MAX_MODULES_PER_FOLDER}, __init__.py included): __init__.py, core.py, "
    )
    assert sizes[3:] == ["addon/loose/ holds Python files but no __init__.py"]

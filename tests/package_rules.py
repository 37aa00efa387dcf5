"""The layer, Blender-import and size rules, checked on the package's import graph as
import_graph.py reads it; each ``check_*`` function returns every violation as a line. The rules
themselves are listed in tests/test_architecture.py's docstring.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

from import_graph import Module, where

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
MAX_MODULES_PER_FOLDER = 15

# The add-on's layers, top to bottom.
ADDON_LAYERS = ("ui", "render", "properties", "scene", "image", "plan")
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


# -- the layers ------------------------------------------------------------------------------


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
                    f"{where(module, imported, root)}; {layer} may import {_may_import(layer)}"
                )
    return violations


# -- Blender imports and sizes ---------------------------------------------------------------


def _blender_imports(module: Module) -> list[str]:
    return sorted(i for i in module.imports if i in BLENDER_MODULES)


def check_plan_without_blender(modules: dict[str, Module], root: Path, package: str) -> list[str]:
    return [
        f"{name} imports {imported} at {where(module, imported, root)}; addon.plan imports no "
        "Blender module, not even inside a function (under `if TYPE_CHECKING:` only)"
        for name, module in sorted(modules.items())
        if layer_of(name, package) == "addon.plan"
        for imported in _blender_imports(module)
    ]


def check_convert_blender(modules: dict[str, Module], root: Path, package: str) -> list[str]:
    allowed = {f"{package}.{name}" for name in CONVERT_BPY_MODULES}
    return [
        f"{name} imports {imported} at {where(module, imported, root)}; in convert only "
        f"{', '.join(sorted(allowed))} (the openvdb locator) imports bpy"
        for name, module in sorted(modules.items())
        if layer_of(name, package) == "convert" and name not in allowed
        for imported in _blender_imports(module)
    ]


def _functions(
    tree: ast.AST, prefix: str = ""
) -> Iterator[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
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

"""The package's architecture, read from its source with ``ast`` (nothing is imported): the
checkers are in import_graph.py (the imports, as it documents them, and the cycles) and
package_rules.py (the layers, Blender imports and sizes); these tests run them.

Rules, the layers from top to bottom:

- ``label_volumes`` (its ``__init__``), ``__main__``, ``cli`` and ``api``: anything;
- ``label_volumes.addon`` (its ``__init__``, which registers the UI): the add-on and convert;
- ``addon.ui`` > ``addon.render`` > ``addon.properties`` > ``addon.scene`` > ``addon.image`` >
  ``addon.plan``: each imports only the layers below it, ``addon.compat`` and ``convert``;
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
from pathlib import Path

import pytest

from import_graph import Module, check_cycles, imports_of, read_package
from package_rules import (
    MAX_FUNCTION_LINES,
    MAX_MODULES_PER_FOLDER,
    check_convert_blender,
    check_folders_are_packages,
    check_layers,
    check_plan_without_blender,
    check_sizes,
)

PACKAGE = "label_volumes"
PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the repository root is the package


def _report(violations: list[str], what: str) -> str:
    """The violations as a failing assertion's message: a count, then one per line."""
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
    assert imports_of(module, paths) == {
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
        "properties, scene, image, plan or convert, or add it to the layers "
        "(tests/test_architecture.py and [tool.importlinter] in pyproject.toml)",
        # `from ..scene import atlas` imports the package scene (its __init__) and scene.atlas
        "pkg.addon.plan.jobs (addon.plan) imports pkg.addon.scene (addon.scene) at "
        "addon/plan/jobs.py:2; addon.plan may import addon.compat, convert",
        "pkg.addon.plan.jobs (addon.plan) imports pkg.addon.scene.atlas (addon.scene) at "
        "addon/plan/jobs.py:2; addon.plan may import addon.compat, convert",
        "pkg.addon.render.settings (addon.render) imports pkg.cli (top) at "
        "addon/render/settings.py:1; addon.render may import addon.properties, addon.scene, "
        "addon.image, addon.plan, addon.compat, convert",
        "pkg.addon.scene.atlas (addon.scene) imports pkg.addon.ui (addon.ui) at "
        "addon/scene/atlas.py:3; addon.scene may import addon.image, addon.plan, "
        "addon.compat, convert",
        "pkg.addon.scene.atlas (addon.scene) imports pkg.addon.ui.panel (addon.ui) at "
        "addon/scene/atlas.py:3; addon.scene may import addon.image, addon.plan, "
        "addon.compat, convert",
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


def test_every_package_folder_ships():
    """pyproject.toml lists every folder of the package that has an ``__init__.py``: a
    sub-package left out would be missing from an installed wheel (the editable install of the
    tests would not notice)."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    listed = set(
        tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    skip = {"tests", "benchmarks", "build", "dist", "data"}
    found = {"label_volumes"} | {
        "label_volumes." + ".".join(p.parent.relative_to(root).parts)
        for p in root.rglob("__init__.py")
        if p.parent != root
        and p.parent.relative_to(root).parts[0] not in skip
        and not p.parent.relative_to(root).parts[0].startswith(".")
    }
    assert found == listed

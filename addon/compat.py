"""What differs between the Blender versions Label Volumes supports: 5.0, 5.1 and 5.2 LTS.

The Python API the add-on uses is the same in all of them. Measured by listing the RNA properties
of ``scene.cycles``, ``scene.render``, ``scene.view_settings``, Volume, Camera, Material and
every shader node the materials build (with their input and output sockets) in bpy 5.0.1 and
5.2.3: everything 5.0.1 has, 5.2.3 has unchanged; 5.2 only adds properties (the Cycles texture
cache, ``use_pixel_jitter``, nodes' ``panel_states``). The extension tool's ``build`` and
``validate`` flags are also the same. So the add-on itself holds no version checks; what differs
is around it, and lives here:

- the embedded Python and numpy: Blender 5.0 runs CPython 3.11 with numpy 1.26, 5.1 and 5.2 run
  CPython 3.13 with numpy 2.x (the extension bundles a vtk wheel for each Python; Blender
  installs the one that matches its own);
- the folder of the extension tool inside a bpy wheel, ``bpy/<major>.<minor>/scripts/...``;
- what bpy imports from its environment: 5.2's extension manager imports ``cattrs`` and
  ``requests`` (real Blender bundles them in its Python; the bpy wheel declares them);
- what bpy leaves in the environment: 5.2 sets ``OCIO`` to its own colour configuration (at the C
  level: Python's ``os.environ`` does not show it), so every process a bpy process starts
  inherits it, and a bpy 5.2 imported there logs ``color_management | Using OCIO=...`` on
  stdout, which breaks the command line's one summary line: :func:`forget_inherited_ocio`.

Any future version difference belongs in this module. It imports neither bpy nor numpy.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
from pathlib import Path

# Blender (major, minor) -> the CPython (major, minor) it embeds. One bundled wheel per value.
BLENDER_PYTHON: dict[tuple[int, int], tuple[int, int]] = {
    (5, 0): (3, 11),
    (5, 1): (3, 13),
    (5, 2): (3, 13),
}

# The bpy release each supported Python is developed and tested against (pyproject.toml pins).
TESTED_BPY: dict[tuple[int, int], str] = {(3, 11): "5.0.1", (3, 13): "5.2.3"}


def forget_inherited_ocio() -> bool:
    """Drop ``OCIO`` from this process's environment where it names a bpy wheel's own bundled
    configuration (inherited from a parent process that imported bpy 5.2, see the module
    docstring); an ``OCIO`` of the user's own is kept. Call before importing bpy. Returns
    whether it was dropped."""
    import os

    value = os.environ.get("OCIO", "")
    parts = Path(value).parts
    if "bpy" in parts and parts[-3:] == ("datafiles", "colormanagement", "config.ocio"):
        del os.environ["OCIO"]  # unsetenv: the bpy imported later does not see it either
        return True
    return False


def python_for_blender(version: tuple[int, ...]) -> tuple[int, int]:
    """The CPython (major, minor) of Blender ``version`` (at least major and minor)."""
    key = (version[0], version[1])
    if key not in BLENDER_PYTHON:
        known = ", ".join(f"{a}.{b}" for a, b in BLENDER_PYTHON)
        raise ValueError(f"Blender {key[0]}.{key[1]} is not supported (supported: {known})")
    return BLENDER_PYTHON[key]


def supported_pythons() -> list[tuple[int, int]]:
    """Every CPython (major, minor) some supported Blender runs, oldest first."""
    return sorted(set(BLENDER_PYTHON.values()))


def cpython_tag(python: tuple[int, int]) -> str:
    """The wheel tag of a CPython version: (3, 13) -> ``cp313``."""
    return f"cp{python[0]}{python[1]}"


def bpy_package_dir() -> Path:
    """The installed bpy package folder (raises LookupError where bpy is not installed)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise LookupError("bpy is not installed in this interpreter")
    return Path(next(iter(spec.submodule_search_locations)))


def bpy_scripts_dir(bpy_dir: Path) -> Path:
    """Blender's ``scripts`` folder in a bpy package: ``<bpy>/<major>.<minor>/scripts``."""
    found = sorted(p for p in bpy_dir.glob("*/scripts") if re.fullmatch(r"\d+\.\d+", p.parent.name))
    if len(found) != 1:
        raise LookupError(f"expected one <version>/scripts folder in {bpy_dir}, found {found}")
    return found[0]


def extension_tool(bpy_dir: Path) -> Path:
    """The extension command line tool (``blender_ext.py build|validate ...``) of a bpy package."""
    path = bpy_scripts_dir(bpy_dir) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not path.is_file():
        raise LookupError(f"no extension tool at {path}")
    return path


def extension_valid_tags(bpy_dir: Path) -> Path:
    """The file of tags Blender accepts, for ``blender_ext.py validate --valid-tags``."""
    path = bpy_scripts_dir(bpy_dir) / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    if not path.is_file():
        raise LookupError(f"no tag list at {path}")
    return path


_REQUIREMENT_NAME = re.compile(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)")


def runtime_requirements(name: str = "bpy") -> list[str]:
    """``name`` and every installed distribution it requires, transitively, sorted.

    Requirements behind an extra are left out; requirements not installed here are left out too
    (their environment markers excluded them). For bpy 5.0.1 this is bpy, cython, numpy,
    requests, zstandard and their dependencies; bpy 5.2 adds cattrs (and attrs).
    """
    seen: dict[str, str] = {}
    todo = [name]
    while todo:
        wanted = todo.pop()
        try:
            dist = importlib.metadata.distribution(wanted)
        except importlib.metadata.PackageNotFoundError:
            continue
        key = _normalise(dist.metadata["Name"])
        if key in seen:
            continue
        seen[key] = dist.metadata["Name"]
        for req in dist.requires or []:
            if "extra ==" in req.partition(";")[2]:
                continue
            match = _REQUIREMENT_NAME.match(req)
            if match:
                todo.append(match.group(1))
    return sorted(seen.values(), key=_normalise)


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()

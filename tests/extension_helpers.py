"""The Blender extension tests' shared parts (test_extension_build, test_extension_install):
the manifest, the extension tool of the bpy wheel (its command line and, as a module, the
functions Blender's extension manager decides with), the zips built once per session, and the
isolated site-packages a clean Blender runs with.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path
from types import ModuleType

import pytest

from label_volumes.addon import compat

from helpers import ROOT

__all__ = [
    "BUILD_SCRIPT",
    "MANIFEST",
    "THIS_PYTHON",
    "WHEEL_CACHE",
    "bpy_dir",
    "built_zips",
    "extension_manifest",
    "extension_tool_module",
    "foreign_python_zip",
    "isolated_site",
    "run_extension_tool",
    "zip_manifest",
]


MANIFEST = ROOT / "blender_manifest.toml"
BUILD_SCRIPT = ROOT / ".ci" / "build_extension.py"
WHEEL_CACHE = Path(
    os.environ.get("LABEL_VOLUMES_WHEEL_CACHE", Path.home() / ".cache/label-volumes/wheels")
)
#: The Python running the suite (and so the Blender of its bpy).
THIS_PYTHON = sys.version_info[:2]
#: A built zip's name: <id>-<version>-blender<generation>-<platform>.zip.
ZIP_NAME = re.compile(
    r"(?P<stem>[a-z_]+-[\d.]+)-blender(?P<generation>[\w.]+)-(?P<platform>[a-z0-9_]+)\.zip"
)
_BUILT_ZIPS: dict[Path, dict[tuple[str, str], Path]] = {}  # per session (its base temporary folder)


def bpy_dir() -> Path:
    """The installed bpy package folder; skips the test where bpy is not installed."""
    try:
        return compat.bpy_package_dir()
    except LookupError:
        pytest.skip("bpy is not installed")


def extension_manifest() -> dict:
    """blender_manifest.toml, parsed."""
    return tomllib.loads(MANIFEST.read_text("utf-8"))


def zip_manifest(path: Path) -> dict:
    """The blender_manifest.toml inside a built zip, parsed."""
    with zipfile.ZipFile(path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))


def run_extension_tool(*args: str) -> subprocess.CompletedProcess:
    """Run this bpy's extension command line tool (``blender_ext.py ARGS``)."""
    cmd = [sys.executable, str(compat.extension_tool(bpy_dir())), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def extension_tool_module() -> ModuleType:
    """This bpy's extension tool as a module (Blender's extension manager imports it too)."""
    spec = importlib.util.spec_from_file_location("blender_ext", compat.extension_tool(bpy_dir()))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def built_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """Build every zip into a temporary folder, as `make extension` does (the wheels come from,
    or go into, the shared download cache and are linked into wheels/); once per test session,
    for the ``built`` fixtures of both extension test files. Keyed by (generation, platform)
    as the file names say them: ``("5.0", "linux-x64")`` for ``...-blender5.0-linux_x64.zip``."""
    base = tmp_path_factory.getbasetemp()
    if base in _BUILT_ZIPS:
        return _BUILT_ZIPS[base]
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, str(BUILD_SCRIPT), "--output-dir", str(out), "--cache", str(WHEEL_CACHE)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    zips = {}
    for path in sorted(out.iterdir()):
        found = ZIP_NAME.fullmatch(path.name)
        assert found, f"{path.name} does not say its Blender generation and platform"
        zips[found["generation"], found["platform"].replace("_", "-")] = path
    _BUILT_ZIPS[base] = zips
    return zips


def _top_level_entries(dist: importlib.metadata.Distribution) -> set[str]:
    """The names a distribution installs directly into site-packages (packages, modules,
    its .dist-info and .libs folders), from its RECORD."""
    return {
        f.parts[0]
        for f in dist.files or []
        if f.parts and f.parts[0] not in ("..", "__pycache__") and len(f.parts[0]) > 0
    }


def isolated_site(folder: Path) -> tuple[Path, set[str]]:
    """A folder with symlinks to only bpy and the distributions it requires (numpy; since 5.2
    also cattrs, which its extension manager imports at start-up), as real Blender bundles
    them in its Python. Returns the folder and the linked names."""
    folder.mkdir()
    site = bpy_dir().parent
    names: set[str] = set()
    for dist_name in compat.runtime_requirements("bpy"):
        dist = importlib.metadata.distribution(dist_name)
        assert Path(dist.locate_file("")).resolve() == site.resolve(), dist_name
        names |= _top_level_entries(dist)
    for name in sorted(names):
        if (site / name).exists():
            (folder / name).symlink_to(site / name)
    assert not any(n.startswith(("vtk", "label_volumes", "label-volumes")) for n in names), names
    return folder, names


def foreign_python_zip(folder: Path) -> Path:
    """A tiny extension whose one wheel is for CPython 3.99, built with this Blender's tool."""
    src = folder / "src"
    (src / "wheels").mkdir(parents=True)
    (src / "__init__.py").write_text("def register():\n    pass\n\n\ndef unregister():\n    pass\n")
    wheel = "probe-1.0-cp399-cp399-any.whl"
    with zipfile.ZipFile(src / "wheels" / wheel, "w") as zf:
        zf.writestr("probe/__init__.py", "")
    (src / "blender_manifest.toml").write_text(
        'schema_version = "1.0.0"\nid = "label_volumes_probe"\nversion = "1.0.0"\n'
        'name = "Probe"\ntagline = "Probe"\nmaintainer = "Label Volumes"\ntype = "add-on"\n'
        f'blender_version_min = "5.0.0"\nlicense = ["SPDX:GPL-3.0-or-later"]\n'
        f'wheels = ["./wheels/{wheel}"]\n',
        "utf-8",
    )
    out = folder / "out"
    out.mkdir()
    result = run_extension_tool("build", "--source-dir", str(src), "--output-dir", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    (built,) = out.glob("*.zip")
    return built

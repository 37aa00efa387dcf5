"""The Blender extension tests' shared parts (test_extension_build, test_extension_install):
the manifest, the extension tool of the bpy wheel, and the zips built once per session.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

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
    "run_extension_tool",
]


MANIFEST = ROOT / "blender_manifest.toml"
BUILD_SCRIPT = ROOT / ".ci" / "build_extension.py"
WHEEL_CACHE = Path(
    os.environ.get("LABEL_VOLUMES_WHEEL_CACHE", Path.home() / ".cache/label-volumes/wheels")
)
#: The Python running the suite (and so the Blender of its bpy).
THIS_PYTHON = sys.version_info[:2]
_BUILT_ZIPS: dict[Path, dict[str, Path]] = {}  # per session (its base temporary folder)


def bpy_dir() -> Path:
    """The installed bpy package folder; skips the test where bpy is not installed."""
    try:
        return compat.bpy_package_dir()
    except LookupError:
        pytest.skip("bpy is not installed")


def extension_manifest() -> dict:
    """blender_manifest.toml, parsed."""
    return tomllib.loads(MANIFEST.read_text("utf-8"))


def run_extension_tool(*args: str) -> subprocess.CompletedProcess:
    """Run this bpy's extension command line tool (``blender_ext.py ARGS``)."""
    cmd = [sys.executable, str(compat.extension_tool(bpy_dir())), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def built_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Build every platform's zip into a temporary folder, as `make extension` does (the vtk
    wheels come from, or go into, the shared download cache and are linked into wheels/); once
    per test session, for the ``built`` fixtures of both extension test files."""
    base = tmp_path_factory.getbasetemp()
    if base in _BUILT_ZIPS:
        return _BUILT_ZIPS[base]
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, str(BUILD_SCRIPT), "--output-dir", str(out), "--cache", str(WHEEL_CACHE)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    m = extension_manifest()
    zips = {p: out / f"{m['id']}-{m['version']}-{p.replace('-', '_')}.zip" for p in m["platforms"]}
    for path in zips.values():
        assert path.is_file(), result.stdout
    _BUILT_ZIPS[base] = zips
    return zips

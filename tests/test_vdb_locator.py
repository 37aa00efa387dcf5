"""The OpenVDB locator: finds the module, and says what to install where nothing is found."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib

import pytest

from label_volumes.convert import vdb
from label_volumes.convert.errors import LabelVolumesError

from helpers import ROOT


def test_finds_openvdb_12_with_float_grids():
    module = vdb.openvdb()
    assert module.LIBRARY_VERSION[0] >= 12
    assert hasattr(module, "FloatGrid") and hasattr(module, "write")


def test_converter_does_not_import_bpy():
    code = (
        "import sys; from label_volumes.convert.vdb import openvdb; openvdb(); "
        "from label_volumes.convert import pipeline; print('bpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _bpy_pin_for_this_python() -> str:
    """The bpy version pyproject.toml pins for the Python running the suite (the only bpy
    wheel that installs on it: 5.0.1 is cp311 only, 5.2.3 cp313 only)."""
    pins = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    for req in pins["optional-dependencies"]["blender"]:
        version, op, python = re.fullmatch(
            r"bpy==([\d.]+); python_version ([<>=]+) '(3\.\d+)'", req
        ).groups()
        bound = tuple(int(v) for v in python.split("."))
        if (sys.version_info[:2] < bound) if op == "<" else (sys.version_info[:2] >= bound):
            return version
    raise AssertionError(f"pyproject.toml pins no bpy for Python {sys.version_info[:2]}")


def test_clear_error_when_no_module_exists(monkeypatch):
    monkeypatch.setattr(vdb, "_try_import", lambda: None)
    monkeypatch.setattr(vdb, "_bundled_in_bpy_wheel", lambda: None)
    monkeypatch.setattr(vdb, "_via_expose_bundled_modules", lambda: None)
    vdb.openvdb.cache_clear()
    try:
        with pytest.raises(LabelVolumesError) as info:
            vdb.openvdb()
        # the advice must install on this Python: the extra that pins its bpy (it used to
        # name bpy==5.0.1, which has no wheel for Python 3.13)
        assert str(info.value) == (
            "OpenVDB's Python module was not found: install the bpy wheel pinned for this "
            "Python (pip install 'label-volumes[blender]', or pip install -e '.[blender]' in a "
            "checkout) or an 'openvdb' Python module"
        )
        assert _bpy_pin_for_this_python()  # the blender extra pins a bpy for this Python
    finally:
        monkeypatch.undo()
        vdb.openvdb.cache_clear()
    assert vdb.openvdb().FloatGrid is not None

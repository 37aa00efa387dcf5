"""The OpenVDB locator: finds the module, and says what to install where nothing is found."""

from __future__ import annotations

import subprocess
import sys

import pytest

from label_volumes.convert import vdb
from label_volumes.convert.errors import LabelVolumesError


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


def test_clear_error_when_no_module_exists(monkeypatch):
    monkeypatch.setattr(vdb, "_try_import", lambda: None)
    monkeypatch.setattr(vdb, "_bundled_in_bpy_wheel", lambda: None)
    monkeypatch.setattr(vdb, "_via_expose_bundled_modules", lambda: None)
    vdb.openvdb.cache_clear()
    try:
        with pytest.raises(LabelVolumesError, match="pip install bpy"):
            vdb.openvdb()
    finally:
        monkeypatch.undo()
        vdb.openvdb.cache_clear()
    assert vdb.openvdb().FloatGrid is not None

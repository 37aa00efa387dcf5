"""What addon/compat.py does around bpy: an OCIO inherited from a bpy 5.2 process is dropped."""

from __future__ import annotations

import os


def test_an_inherited_ocio_of_bpy_is_dropped_and_the_users_own_kept(monkeypatch):
    """A process started by one with bpy 5.2 imported inherits bpy's OCIO (set at the C level),
    and bpy then logs "Using OCIO=..." on stdout: the command line drops that value first."""
    from label_volumes.addon.compat import forget_inherited_ocio

    bundled = "/x/site-packages/bpy/5.2/datafiles/colormanagement/config.ocio"
    monkeypatch.setenv("OCIO", bundled)
    assert forget_inherited_ocio() is True
    assert "OCIO" not in os.environ
    monkeypatch.setenv("OCIO", "/studio/aces/config.ocio")
    assert forget_inherited_ocio() is False
    assert os.environ["OCIO"] == "/studio/aces/config.ocio"
    monkeypatch.delenv("OCIO")
    assert forget_inherited_ocio() is False

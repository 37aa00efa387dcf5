"""Shared fixtures: the sample and the seed atlas, and a Blender reset.

The paths themselves live in helpers.py (with the other test helpers); they are re-exported
here for tests that still import them from conftest.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import DATA, ROOT, SAMPLE_COLORS, SAMPLE_LABELS, SEED_ATLAS, SEED_REFERENCE, SHARED

__all__ = ["DATA", "ROOT", "SEED_ATLAS", "SEED_REFERENCE", "SHARED"]


@pytest.fixture
def sample_labels() -> Path:
    """The synthetic sample label field committed in data/."""
    return SAMPLE_LABELS


@pytest.fixture
def sample_colors() -> Path:
    """The colour table of the sample label field."""
    return SAMPLE_COLORS


@pytest.fixture
def seed_atlas() -> Path:
    """The seed's brain atlas folder in ../shared; skips the test where it is absent."""
    if not (SEED_ATLAS / "brain_segmentation.mha").is_file():
        pytest.skip("seed atlas not found in ../shared/seed/nac_brain_atlas")
    return SEED_ATLAS


@pytest.fixture
def blender():
    """A factory-fresh, empty Blender session (the bpy module), reset after the test too."""
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)

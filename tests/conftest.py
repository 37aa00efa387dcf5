"""Shared fixtures: paths to the sample and the seed atlas, and a Blender reset."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
SHARED = ROOT.parent / "shared"
SEED_ATLAS = SHARED / "seed" / "nac_brain_atlas"
SEED_REFERENCE = SHARED / "seed" / "reference"


@pytest.fixture
def sample_labels() -> Path:
    """The synthetic sample label field committed in data/."""
    return DATA / "sample_labels.mha"


@pytest.fixture
def sample_colors() -> Path:
    """The colour table of the sample label field."""
    return DATA / "sample_colors.txt"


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

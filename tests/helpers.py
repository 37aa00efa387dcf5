"""Test helpers in one place: sample paths, the CLI runner, PNG pixels and VDB grids read
back, snapshots, and the add-on UI tests' fixtures (``addon``, ``loaded``) and helpers. The reader
tests' synthetic volume is in reader_volume.py, the extension tests' parts in
extension_helpers.py.

Everything here reads results independently of the code under test where it can: PNGs through
VTK's codec, VDB files through OpenVDB alone, as another tool would.

Snapshots (tests/snapshots/*.json) are compared, never written, by a normal run: a missing or
different snapshot fails. To write them after an intended change, run the tests that use them
with ``LV_UPDATE_SNAPSHOTS=1``::

    LV_UPDATE_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_materials.py tests/test_clip.py

and review the diff of tests/snapshots/ before committing it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from label_volumes.addon.image.png import read_png, to_levels
from label_volumes.cli import main
from label_volumes.convert.colors import linear_to_srgb
from label_volumes.convert.vdb import openvdb

__all__ = [
    "COLORS",
    "DATA",
    "ROOT",
    "SAMPLE",
    "SAMPLE_COLORS",
    "SAMPLE_LABELS",
    "SEED_ATLAS",
    "SEED_REFERENCE",
    "SHARED",
    "SNAPSHOTS",
    "UPDATE_SNAPSHOTS_ENV",
    "FakeLayout",
    "addon",
    "check_snapshot",
    "dense",
    "loaded",
    "read_grids",
    "read_png",
    "read_rgb_levels",
    "render_pixels",
    "run",
    "sample_scene",
    "sky_world",
    "srgb8",
    "structure_items",
]

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
SHARED = ROOT.parent / "shared"
SEED_ATLAS = SHARED / "seed" / "nac_brain_atlas"
SEED_REFERENCE = SHARED / "seed" / "reference"
#: The synthetic sample label field committed in data/ and its colour table.
SAMPLE_LABELS = DATA / "sample_labels.mha"
SAMPLE_COLORS = DATA / "sample_colors.txt"
SNAPSHOTS = Path(__file__).resolve().parent / "snapshots"
UPDATE_SNAPSHOTS_ENV = "LV_UPDATE_SNAPSHOTS"
#: The same as strings, for command lines.
SAMPLE = str(SAMPLE_LABELS)
COLORS = str(SAMPLE_COLORS)


def rotation(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    """The 3x3 rotation by ``angle`` radians about ``axis`` (Rodrigues' formula)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def load_sample_truth() -> tuple[np.ndarray, dict]:
    """The sample's label array as stored and its geometry, straight from its generator."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_sample", DATA / "make_sample.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.make_labels()


def truth_world(geometry: dict, ijk: np.ndarray) -> np.ndarray:
    """World mm of voxel indices (N, 3) from a generator's geometry dict, independently of
    the readers: ``origin + direction @ (spacing * ijk)``."""
    d, sp, o = (np.asarray(geometry[k], float) for k in ("direction", "spacing", "origin"))
    return np.asarray(ijk, float) * sp @ d.T + o


def run(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``label-volumes ARGS`` in this process: (exit code, stdout, stderr).

    argparse's own exits (``SystemExit``) are returned as their exit code.
    """
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def check_snapshot(name: str, snap: dict, folder: Path = SNAPSHOTS) -> None:
    """Assert that ``snap`` equals the stored snapshot ``folder/name.json``.

    A missing snapshot fails; with $LV_UPDATE_SNAPSHOTS=1 the snapshot is (re)written instead.
    """
    path = folder / f"{name}.json"
    if os.environ.get(UPDATE_SNAPSHOTS_ENV) == "1":
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(snap, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    if not path.is_file():
        pytest.fail(
            f"no snapshot {path}: write it with {UPDATE_SNAPSHOTS_ENV}=1 and review it", False
        )
    assert snap == json.loads(path.read_text(encoding="utf-8"))


def sample_scene(width: int, height: int, preset: str = "draft") -> str:
    """The top of a ``--scene`` TOML rendering the sample with its colours (before the
    ``[[render]]`` tables and any other top-level keys)."""
    return (
        f'source = "{SAMPLE}"\ncolors = "{COLORS}"\nsize = [{width}, {height}]\n'
        f'preset = "{preset}"\n'
    )


def sky_world(bpy, scene) -> tuple:
    """A world as users build it: a Sky Texture linked into the Background, strength 3.
    Returns (world, background node, sky node)."""
    world = bpy.data.worlds.new("Sky")
    scene.world = world
    tree = world.node_tree
    bg = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    sky = tree.nodes.new("ShaderNodeTexSky")
    tree.links.new(sky.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 3.0
    return world, bg, sky


def srgb8(linear: float) -> float:
    """The 8-bit sRGB code of a linear value."""
    return 255.0 * float(linear_to_srgb(linear))


def read_rgb_levels(path: Path) -> np.ndarray:
    """A PNG's RGB as float64 in 8-bit levels, row 0 at the top."""
    return to_levels(read_png(path))


def read_grids(path: Path) -> list:
    """Every grid of a VDB file."""
    grids, _ = openvdb().readAll(str(path))
    return grids


def dense(grid) -> tuple[np.ndarray, tuple[int, int, int]]:
    """The grid's active bounding box as a dense float32 array and its first index."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    shape = tuple(h - low + 1 for low, h in zip(lo, hi, strict=True))
    a = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(a, ijk=lo)
    return a, tuple(lo)


# --- the add-on UI (test_ui_*.py, test_render_batch.py) -----------------------------------------
# Fixtures here are used by importing them into a test module: ``addon = helpers.addon``.


@pytest.fixture
def addon(blender, tmp_path, monkeypatch):
    """The add-on registered in a fresh session, with a private atlas cache."""
    import label_volumes

    monkeypatch.setenv("LABEL_VOLUMES_CACHE", str(tmp_path / "cache"))
    label_volumes.register()
    yield blender
    label_volumes.unregister()


@pytest.fixture
def loaded(addon, sample_labels, sample_colors):
    """The sample imported through the operator; returns the atlas root."""
    bpy = addon
    result = bpy.ops.label_volumes.import_label_field(
        filepath=str(sample_labels), color_table=str(sample_colors)
    )
    assert result == {"FINISHED"}
    return bpy.context.scene.label_volumes.atlas


def structure_items(root):
    """The atlas root's structure list items by label."""
    return {item.label: item for item in root.label_volumes.structures}


def render_pixels(bpy, path: Path) -> np.ndarray:
    """A rendered image read back through Blender: float32 RGBA (height, width, 4), row 0 at
    the bottom."""
    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        px = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(image)
    return px.reshape(h, w, 4)


class FakeLayout:
    """Records what a panel draws; checks every property and operator it names exists."""

    def __init__(self, calls):
        self.calls = calls
        self.use_property_split = False
        self.ui_units_x = 0

    def _sub(self, *args, **kwargs):
        return FakeLayout(self.calls)

    row = column = box = split = grid_flow = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{data} has no property {name!r}"
        self.calls.append(("prop", name))

    def operator(self, idname, **kwargs):
        import bpy

        module, op = idname.split(".")
        assert op in dir(getattr(bpy.ops, module)), f"no operator {idname}"
        self.calls.append(("operator", idname))
        return SimpleNamespace()

    def label(self, **kwargs):
        self.calls.append(("label", kwargs.get("text", "")))

    def template_list(self, listtype, list_id, data, propname, active_data, active_prop, **kw):
        import bpy

        assert hasattr(bpy.types, listtype)
        assert propname in data.bl_rna.properties and active_prop in data.bl_rna.properties
        self.calls.append(("list", propname))

"""Installing the built extension zip into a clean Blender.

The test installs into the Blender of the interpreter running the suite (5.0 in ``.venv``,
5.2 LTS in ``.venv313``; ``make test`` covers one, ``.ci/run`` both). It runs Blender (the bpy
module) in a subprocess that can see nothing but the standard library and bpy with its declared
requirements (numpy, and since 5.2 ``cattrs``, which the extension manager imports):
``python -I -S`` (no site-packages, no PYTHON* variables, no script or working folder on
``sys.path``) plus one temporary folder holding symlinks to just those distributions, as real
Blender bundles them in its Python. So ``vtk``, ``tifffile``, ``zarr`` (with ``numcodecs``)
and ``label_volumes`` can only come from the zip, which the subprocess checks before and after
installing it; there it imports the sample through the operator and loads BrainGlobe folders
and OME-Zarr label images through Load Atlas Folder. It installs the linux-x64 zip of its own
Blender generation (blender5.0 on 5.0, blender5.1_and_later on 5.2), after Blender refused the
other generation's for its version range. The zips are built once per session for
this file and test_extension_build.py (extension_helpers.built_zips). Deselect this slow test with
``-m "not extension"``.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from extension_helpers import (
    THIS_PYTHON,
    bpy_dir,
    built_zips,
    foreign_python_zip,
    isolated_site,
    zip_manifest,
)

from label_volumes.addon import compat

from helpers import ROOT
from zarr_fixtures import (
    STRUCTURES,
    bg_annotation,
    multiscales,
    write_brainglobe_classic,
    write_brainglobe_v3,
    write_ome_zarr2,
    write_ome_zarr3,
)

EXPECTED_STRUCTURES = 12  # labels in data/sample_colors.txt besides background
THIS = f"{THIS_PYTHON[0]}.{THIS_PYTHON[1]}"  # this Python's version, as in paths and messages
#: Python -> the generation of its zips, as their names say it; and the other generation's zip,
#: with the version range Blender refuses it for.
OWN_GENERATION = {(3, 11): "5.0", (3, 13): "5.1_and_later"}
OTHER_GENERATION = {
    (3, 11): ("5.1_and_later", "doesn't meet the minimum supported version (5.1.0)"),
    (3, 13): ("5.0", "must be less than the maximum version (5.1.0)"),
}


extension = pytest.mark.extension  # deselect with -m "not extension"


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[tuple[str, str], Path]:
    """Every zip, built once per test session (extension_helpers.built_zips)."""
    return built_zips(tmp_path_factory)


# --- installing into a clean Blender ------------------------------------------------------------

# Runs under `python -I -S` with argv: site_dir zip foreign_zip other_zip user_resources repo
# out_dir atlases (JSON: name -> a BrainGlobe or OME-Zarr folder for Load Atlas Folder).
INSTALL_SCRIPT = r"""
import contextlib, io, json, os, sys, time

site_dir, zip_path, foreign_zip, other_zip, user_resources, repo, out_dir, atlases = sys.argv[1:9]
sys.path.insert(0, site_dir)
report = {"sys_path": list(sys.path), "python": list(sys.version_info[:2])}


def missing(name):
    try:
        __import__(name)
    except ImportError:
        return True
    return False


# Nothing of the project or of the .venv is reachable before the install.
report["before"] = {
    n: missing(n)
    for n in ("vtk", "vtkmodules", "label_volumes", "nibabel", "tifffile", "zarr", "numcodecs")
}

t = time.perf_counter()
import bpy
import addon_utils
import numpy

report["bpy_seconds"] = time.perf_counter() - t
report["blender"] = list(bpy.app.version)
report["numpy"] = numpy.__version__

# An extension whose only wheel is for a Python this Blender does not run is refused (Blender
# raises and leaves it disabled, its wheel not installed): what keeps the manifest's open
# version range honest.
try:
    bpy.ops.extensions.package_install_files(
        filepath=foreign_zip, repo="user_default", enable_on_install=True)
    report["foreign_error"] = None
except RuntimeError as exc:
    report["foreign_error"] = str(exc)
probe = "bl_ext.user_default.label_volumes_probe"
report["foreign_enabled"] = probe in bpy.context.preferences.addons
report["foreign_wheel_missing"] = missing("probe")

# The other Blender generation's zip is refused for its version range: Blender says why (on
# stdout; the operator still finishes) and installs nothing.
said = io.StringIO()
with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
    try:
        bpy.ops.extensions.package_install_files(
            filepath=other_zip, repo="user_default", enable_on_install=True)
    except RuntimeError as exc:
        print(exc)
report["other_said"] = said.getvalue()
report["other_installed"] = os.path.exists(
    os.path.join(user_resources, "extensions", "user_default", "label_volumes"))
report["other_vtk_missing"] = missing("vtk")

t = time.perf_counter()
report["install"] = sorted(bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo="user_default", enable_on_install=True))
report["install_seconds"] = time.perf_counter() - t
name = "bl_ext.user_default.label_volumes"
module = sys.modules.get(name)
report["module_file"] = getattr(module, "__file__", None)
report["enabled"] = name in bpy.context.preferences.addons
report["addon_loaded"] = addon_utils.check(name)[1]
report["installed_wheels"] = sorted(
    os.listdir(os.path.join(os.path.dirname(module.__file__), "wheels")))

import vtk
import importlib.metadata

report["vtk_file"] = vtk.__file__
report["vtk_version"] = vtk.vtkVersion.GetVTKVersion()
vtk_dist = importlib.metadata.distribution("vtk")
report["vtk_dist"] = str(vtk_dist._path)
report["vtk_wheel_tags"] = vtk_dist.read_text("WHEEL").split()
report["vtk_dists"] = sorted(
    n for n in os.listdir(os.path.dirname(report["vtk_dist"])) if n.startswith("vtk-")
)

# The atlas readers' modules, from the zip's wheels: where they load from and which version.
report["readers"] = {}
for dist, module_name in (("tifffile", "tifffile"), ("zarr", "zarr"), ("numcodecs", "numcodecs")):
    mod = __import__(module_name)
    report["readers"][dist] = {
        "file": mod.__file__,
        "version": importlib.metadata.version(dist),
        "dist": str(importlib.metadata.distribution(dist)._path),
    }

# The add-on's own converter, as installed, reads the sample with the zip's vtk and writes VDBs.
convert = __import__(name + ".convert.pipeline", fromlist=["convert"])
t = time.perf_counter()
result = convert.convert(
    os.path.join(repo, "data", "sample_labels.mha"),
    os.path.join(out_dir, "converted"),
    convert.ConvertOptions(colors=os.path.join(repo, "data", "sample_colors.txt")),
)
report["convert_structures"] = len(result.manifest.structures)
report["convert_seconds"] = time.perf_counter() - t

# The import operator (File > Import), as a user runs it from the panel.
report["operator"] = "import_label_field" in dir(bpy.ops.label_volumes)
if report["operator"]:
    t = time.perf_counter()
    report["import"] = sorted(bpy.ops.label_volumes.import_label_field(
        filepath=os.path.join(repo, "data", "sample_labels.mha"),
        color_table=os.path.join(repo, "data", "sample_colors.txt"),
    ))
    report["import_seconds"] = time.perf_counter() - t
    volumes = [o for o in bpy.data.objects if o.type == "VOLUME"]
    report["volumes"] = len(volumes)
    for o in volumes:
        o.data.grids.load()
    report["volumes_loaded"] = sum(1 for o in volumes if o.data.grids.is_loaded)

# Load Atlas Folder, as from the panel: BrainGlobe folders (tifffile; zarr for version 3) and
# OME-Zarr label images (zarr), converted into the cache by the installed add-on.
item_label = __import__(name + ".addon.properties.tree", fromlist=["item_label"]).item_label
report["atlases"] = {}
for key, folder in json.loads(atlases).items():
    entry = report["atlases"][key] = {}
    try:
        entry["result"] = sorted(bpy.ops.label_volumes.load_atlas(directory=folder))
    except RuntimeError as exc:
        entry["result"] = [str(exc)]
        continue
    items = bpy.context.scene.label_volumes.atlas.label_volumes.structures
    entry["rows"] = [[item_label(i), i.name, i.is_group] for i in items]
    loaded = 0
    for i in items:
        if i.object is not None and i.object.type == "VOLUME":
            i.object.data.grids.load()
            loaded += i.object.data.grids.is_loaded
    entry["volumes_loaded"] = loaded

# Every loaded module whose file is inside the repository (bpy and its requirements are, via
# the virtual environment the suite runs in).
report["modules_in_repo"] = sorted(
    os.path.relpath(os.path.realpath(f), repo)
    for mod in list(sys.modules.values())
    if (f := getattr(mod, "__file__", None)) and os.path.realpath(f).startswith(repo + os.sep)
)
print("REPORT " + json.dumps(report), flush=True)
"""


def _install_in_clean_blender(
    zip_path: Path, other_zip: Path, tmp_path: Path
) -> tuple[dict, str, Path, set[str], dict[str, Path]]:
    """Run INSTALL_SCRIPT on ``zip_path`` (``other_zip`` first, to be refused) in an isolated
    Blender and read its report. Returns the report, the end of the output (for messages),
    Blender's user resources folder, the names linked into the isolated site and the atlas
    folders offered to Load Atlas Folder."""
    site, linked = isolated_site(tmp_path / "site")
    foreign = foreign_python_zip(tmp_path / "foreign")
    user_resources = tmp_path / "blender_user"
    user_resources.mkdir()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    script = tmp_path / "install_and_import.py"
    script.write_text(INSTALL_SCRIPT, "utf-8")
    atlases = _atlas_folders(tmp_path / "atlases")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["BLENDER_USER_RESOURCES"] = str(user_resources)
    env["LABEL_VOLUMES_CACHE"] = str(out_dir / "cache")  # where the import operator converts
    cmd = [sys.executable, "-I", "-S", str(script), str(site), str(zip_path)]
    cmd += [str(foreign), str(other_zip), str(user_resources), str(ROOT), str(out_dir)]
    cmd.append(json.dumps({k: str(v) for k, v in atlases.items()}))
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=out_dir, env=env)
    lines = [line for line in result.stdout.splitlines() if line.startswith("REPORT ")]
    log = result.stdout[-3000:] + result.stderr[-3000:]
    # Checked first: a crash at interpreter exit (e.g. OpenVDB grids that crossed threads)
    # shows up as a negative return code after the report was printed.
    assert result.returncode == 0, f"exit code {result.returncode}\n{log}"
    assert len(lines) == 1, log
    report = json.loads(lines[0].removeprefix("REPORT "))
    # Blender's own add-ons (the extension manager among them) registered: none lacked a module
    # (bpy 5.2's extension manager fails without cattrs, yet installs still report FINISHED).
    assert "Exception in module register()" not in result.stdout + result.stderr, log
    return report, log, user_resources, linked, atlases


def _check_clean_python_and_probe(report: dict) -> None:
    """This suite's Blender, Python and numpy; nothing of ours reachable before the install;
    the probe for Python 3.99 refused."""
    # The Blender of this suite, on its own Python and numpy.
    assert tuple(report["python"]) == THIS_PYTHON
    assert compat.python_for_blender(tuple(report["blender"])) == THIS_PYTHON
    assert report["numpy"] == importlib.metadata.version("numpy")

    venv_or_repo = [p for p in report["sys_path"] if p.startswith(str(ROOT))]
    assert not venv_or_repo, venv_or_repo
    assert all(report["before"].values()), report["before"]

    # The probe built for Python 3.99 was refused with Blender's own reason.
    reason = f"This Python version ({THIS}) isn't compatible with (3.99)"
    assert reason in (report["foreign_error"] or ""), report["foreign_error"]
    assert not report["foreign_enabled"] and report["foreign_wheel_missing"], report


def _check_own_generation_only(report: dict, zip_path: Path, user_resources: Path) -> None:
    """The other generation's zip refused for its version range, nothing of it installed; the
    installed extension keeps exactly its zip's wheels, all for this Python. Prints the sizes."""
    blender = ".".join(map(str, report["blender"]))
    reason = f"This Blender version ({blender}) {OTHER_GENERATION[THIS_PYTHON][1]}"
    assert reason in report["other_said"], report["other_said"]
    assert not report["other_installed"] and report["other_vtk_missing"], report
    generated = zip_manifest(zip_path)["build"]["generated"]["wheels"]
    assert report["installed_wheels"] == sorted(Path(w).name for w in generated), report
    tag = compat.cpython_tag(THIS_PYTHON)
    assert all(f"-{tag}-" in w or w.endswith("-none-any.whl") for w in generated), generated
    sizes = {
        p.name: sum(f.stat().st_size for f in p.rglob("*") if f.is_file() and not f.is_symlink())
        for p in (user_resources / "extensions").glob("*/*")
    }
    print(f"{zip_path.name}: {zip_path.stat().st_size / 1e6:.1f} MB, installed (MB):",
          {k: round(v / 1e6, 1) for k, v in sizes.items()})  # fmt: skip


def _check_installed_with_its_vtk(
    report: dict, log: str, user_resources: Path, linked: set[str]
) -> None:
    """The add-on installed and enabled with the zip's vtk, converting and importing the
    sample; nothing but bpy and its requirements loaded from this environment."""
    assert report["install"] == ["FINISHED"], log
    assert report["enabled"] and report["addon_loaded"], log
    assert Path(report["module_file"]).is_relative_to(user_resources), report["module_file"]
    # vtk is the zip's wheel for this Python (and only that one), unpacked into the extensions'
    # shared site-packages.
    assert Path(report["vtk_file"]).is_relative_to(user_resources), report["vtk_file"]
    assert Path(report["vtk_dist"]).is_relative_to(user_resources), report["vtk_dist"]
    assert f"/python{THIS}/site-packages/" in report["vtk_file"], report["vtk_file"]
    tag = compat.cpython_tag(THIS_PYTHON)
    assert f"{tag}-{tag}-manylinux_2_17_x86_64" in report["vtk_wheel_tags"], report
    assert report["vtk_dists"] == [f"vtk-{importlib.metadata.version('vtk')}.dist-info"]
    assert report["vtk_version"] == importlib.metadata.version("vtk")
    assert report["convert_structures"] == EXPECTED_STRUCTURES
    # Only bpy and its requirements may load from this environment (through the symlinks).
    site_rel = os.path.relpath(bpy_dir().parent.resolve(), ROOT)
    allowed = tuple(f"{site_rel}/{name}" for name in linked)
    outside = [f for f in report["modules_in_repo"] if not f.startswith(allowed)]
    assert not outside, outside

    assert report["operator"], "bpy.ops.label_volumes.import_label_field is not registered"
    assert report["import"] == ["FINISHED"], log
    assert report["volumes"] == EXPECTED_STRUCTURES, report
    assert report["volumes_loaded"] == EXPECTED_STRUCTURES, report


def _check_atlas_readers(
    report: dict, log: str, user_resources: Path, atlases: dict[str, Path], zip_path: Path
) -> None:
    """tifffile, zarr and numcodecs from the zip's wheels, and every atlas folder loaded."""
    # tifffile, zarr and numcodecs came from the zip's wheels (the ones for this Python), not
    # from this environment, and read a BrainGlobe folder of each layout and an OME-Zarr label
    # image of each Zarr format through Load Atlas Folder.
    bundled = {
        Path(w).name.split("-")[0]: Path(w).name.split("-")[1]
        for w in zip_manifest(zip_path)["build"]["generated"]["wheels"]
    }
    for dist, found in report["readers"].items():
        assert Path(found["file"]).is_relative_to(user_resources), found
        assert f"/python{THIS}/site-packages/" in found["file"], found
        assert Path(found["dist"]).is_relative_to(user_resources), found
        assert found["version"] == bundled[dist], (dist, found)
    present = {int(v) for v in bg_annotation().flat} - {0}
    bg_rows = sorted([i, n, i not in present] for i, _, n, _, _ in STRUCTURES)
    cells_rows = [[3, "label_3", False], [5, "label_5", False], [7, "nucleus", False]]
    assert set(report["atlases"]) == set(atlases)
    for key, entry in report["atlases"].items():
        assert entry["result"] == ["FINISHED"], (key, entry, log)
        want = bg_rows if key.startswith("brainglobe") else cells_rows
        assert sorted(entry["rows"]) == want, (key, entry["rows"])
        assert entry["volumes_loaded"] == sum(1 for row in want if not row[2]), (key, entry)


@extension
def test_zip_installs_and_imports_in_a_clean_blender(built, tmp_path):
    zip_path = built[OWN_GENERATION[THIS_PYTHON], "linux-x64"]
    other_zip = built[OTHER_GENERATION[THIS_PYTHON][0], "linux-x64"]
    report, log, user_resources, linked, atlases = _install_in_clean_blender(
        zip_path, other_zip, tmp_path
    )
    _check_clean_python_and_probe(report)
    _check_own_generation_only(report, zip_path, user_resources)
    _check_installed_with_its_vtk(report, log, user_resources, linked)
    _check_atlas_readers(report, log, user_resources, atlases, zip_path)


#: A small OME-Zarr label image, (z, y, x) = (4, 6, 8): a box of label 3, one voxel of 7, two
#: of 5; the image-label metadata colours 3 and names 7.
CELLS_COLORS = {
    "image-label": {
        "version": "0.4",
        "colors": [{"label-value": 3, "rgba": [255, 0, 0, 255]}],
        "properties": [{"label-value": 7, "class": "nucleus"}],
    }
}


def _atlas_folders(folder: Path) -> dict[str, Path]:
    """Folders for Load Atlas Folder, written here with this environment's tifffile and zarr
    (tests/zarr_fixtures.py): a BrainGlobe classic folder (annotation.tiff) and a version 3 one
    (a Zarr format 3 annotation), an OME-Zarr label image in NGFF 0.4 (Zarr format 2, written by
    zarr) and 0.5 (format 3, written byte by byte)."""
    cells = np.zeros((4, 6, 8), np.uint32)
    cells[1:3, 2:4, 3:6] = 3
    cells[3, 5, 7] = 7
    cells[0, 0, 0:2] = 5
    axes = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
    ms = multiscales(axes, [[2.0, 1.0, 0.5]], [[0.0, 0.0, 0.0]])
    return {
        "brainglobe_classic": write_brainglobe_classic(folder / "test_mouse_10um_v1.2"),
        "brainglobe_v3": write_brainglobe_v3(folder / "brainglobe"),
        "ngff04": write_ome_zarr2(folder / "a.ome.zarr" / "labels" / "cells", [cells], ms,
                                  CELLS_COLORS),
        "ngff05": write_ome_zarr3(folder / "b.ome.zarr" / "labels" / "cells", [cells], ms,
                                  CELLS_COLORS),
    }  # fmt: skip

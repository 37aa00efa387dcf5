"""The Blender extension: manifest validity, the built zips, and an install into a clean Blender.

The install test runs Blender (the bpy module) in a subprocess that can see nothing but the
standard library, ``bpy`` and ``numpy``: ``python -I -S`` (no site-packages, no PYTHON* variables,
no script or working folder on ``sys.path``) plus one temporary folder holding symlinks to just
those two packages. So ``vtk`` and ``label_volumes`` can only come from the zip, which the
subprocess checks before and after installing it. Deselect the two slow tests with
``-m "not extension"``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import label_volumes

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "blender_manifest.toml"
BUILD_SCRIPT = ROOT / ".ci" / "build_extension.py"
WHEEL_CACHE = Path(
    os.environ.get("LABEL_VOLUMES_WHEEL_CACHE", Path.home() / ".cache/label-volumes/wheels")
)
EXPECTED_STRUCTURES = 12  # labels in data/sample_colors.txt besides background


extension = pytest.mark.extension  # deselect with -m "not extension"


def _bpy_dir() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("bpy is not installed")
    return Path(next(iter(spec.submodule_search_locations)))


def _scripts_dir() -> Path:
    found = sorted(_bpy_dir().glob("*/scripts"))
    assert found, "no scripts folder in the bpy wheel"
    return found[-1]


def _blender_ext() -> Path:
    return _scripts_dir() / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"


def _valid_tags() -> Path:
    return _scripts_dir() / "modules" / "_bpy_internal" / "extensions" / "tags.py"


def _manifest() -> dict:
    return tomllib.loads(MANIFEST.read_text("utf-8"))


def _run_ext(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(_blender_ext()), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


# --- the manifest -------------------------------------------------------------------------------


def test_manifest_matches_the_package():
    m = _manifest()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    assert m["id"] == "label_volumes" == label_volumes.__name__
    assert m["version"] == project["version"] == label_volumes.__version__
    assert m["type"] == "add-on"
    assert m["blender_version_min"] == "5.0.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert len(m["tagline"]) <= 64 and not m["tagline"].endswith(".")
    for reason in m["permissions"].values():
        assert len(reason) <= 64 and not reason.endswith(".")


def test_manifest_bundles_only_the_installed_vtk_for_every_platform():
    m = _manifest()
    vtk_version = importlib.metadata.version("vtk")
    names = [Path(w).name for w in m["wheels"]]
    assert all(w.startswith("./wheels/") for w in m["wheels"])
    assert {n.split("-")[0] for n in names} == {"vtk"}, "only vtk: Blender has numpy, openvdb"
    assert {n.split("-")[1] for n in names} == {vtk_version}, "bundle the vtk that was tested"
    assert all("-cp311-" in n for n in names), "Blender 5.0 runs CPython 3.11"
    assert len(names) == len(m["platforms"])
    assert "linux-x64" in m["platforms"]


def test_manifest_validates_with_blenders_tags():
    result = _run_ext("validate", "--valid-tags", str(_valid_tags()), str(ROOT))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success" in result.stdout


def test_tag_validation_is_really_applied(tmp_path):
    """Guards the test above: a tag Blender does not know must fail with --valid-tags."""
    (tmp_path / "__init__.py").write_text("")
    text = MANIFEST.read_text("utf-8")
    (tmp_path / "blender_manifest.toml").write_text(
        text.replace("tags = [", 'tags = ["No Such Tag", ', 1), "utf-8"
    )
    result = _run_ext("validate", "--valid-tags", str(_valid_tags()), str(tmp_path))
    assert result.returncode != 0
    assert "No Such Tag" in result.stdout + result.stderr


# --- the built zips -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    """Build every platform's zip into a temporary folder, as `make extension` does (the vtk
    wheels come from, or go into, the shared download cache and are linked into wheels/)."""
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, str(BUILD_SCRIPT), "--output-dir", str(out), "--cache", str(WHEEL_CACHE)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    m = _manifest()
    zips = {p: out / f"{m['id']}-{m['version']}-{p.replace('-', '_')}.zip" for p in m["platforms"]}
    for path in zips.values():
        assert path.is_file(), result.stdout
    return zips


RUNTIME_TOP = {"__init__.py", "__main__.py", "cli.py", "blender_manifest.toml", "LICENSE"}
RUNTIME_DIRS = {"convert", "addon", "wheels"}


@extension
def test_zips_hold_only_runtime_files_and_their_own_wheel(built):
    wheel_suffix = {
        "linux-x64": "manylinux_2_17_x86_64.whl",
        "windows-x64": "win_amd64.whl",
        "macos-arm64": "macosx_11_0_arm64.whl",
    }
    sources = {
        p.relative_to(ROOT).as_posix()
        for d in ("convert", "addon")
        for p in (ROOT / d).glob("*.py")
    } | (RUNTIME_TOP - {"blender_manifest.toml"})
    for platform, path in built.items():
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            assert zf.testzip() is None
            manifest = tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))
        stray = {
            n
            for n in names
            if ("/" in n and n.split("/")[0] not in RUNTIME_DIRS)
            or ("/" not in n and n not in RUNTIME_TOP)
            or "__pycache__" in n
            or n.endswith(".pyc")
        }
        assert not stray, f"{path.name} holds files not needed at run time: {sorted(stray)}"
        assert sources <= names, f"{path.name} misses {sorted(sources - names)}"
        wheels = sorted(n for n in names if n.startswith("wheels/"))
        assert len(wheels) == 1 and wheels[0].endswith(wheel_suffix[platform]), wheels
        assert manifest["build"]["generated"]["platforms"] == [platform]
        result = _run_ext("validate", "--valid-tags", str(_valid_tags()), str(path))
        assert result.returncode == 0, result.stdout + result.stderr


# --- installing into a clean Blender ------------------------------------------------------------

# Runs under `python -I -S` with argv: site_dir zip user_resources repo out_dir.
INSTALL_SCRIPT = r"""
import json, os, sys, time

site_dir, zip_path, user_resources, repo, out_dir = sys.argv[1:6]
sys.path.insert(0, site_dir)
report = {"sys_path": list(sys.path)}


def missing(name):
    try:
        __import__(name)
    except ImportError:
        return True
    return False


# Nothing of the project or of the .venv is reachable before the install.
report["before"] = {n: missing(n) for n in ("vtk", "vtkmodules", "label_volumes", "nibabel")}

t = time.perf_counter()
import bpy
import addon_utils

report["bpy_seconds"] = time.perf_counter() - t
t = time.perf_counter()
report["install"] = sorted(bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo="user_default", enable_on_install=True))
report["install_seconds"] = time.perf_counter() - t
name = "bl_ext.user_default.label_volumes"
module = sys.modules.get(name)
report["module_file"] = getattr(module, "__file__", None)
report["enabled"] = name in bpy.context.preferences.addons
report["addon_loaded"] = addon_utils.check(name)[1]

import vtk
import importlib.metadata

report["vtk_file"] = vtk.__file__
report["vtk_version"] = vtk.vtkVersion.GetVTKVersion()
report["vtk_dist"] = str(importlib.metadata.distribution("vtk")._path)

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

# The import operator (File > Import); it may still be missing while the add-on grows.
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

# Every loaded module whose file is inside the repository (bpy and numpy are, via .venv).
report["modules_in_repo"] = sorted(
    os.path.relpath(os.path.realpath(f), repo)
    for mod in list(sys.modules.values())
    if (f := getattr(mod, "__file__", None)) and os.path.realpath(f).startswith(repo + os.sep)
)
print("REPORT " + json.dumps(report), flush=True)
"""


def _isolated_site(folder: Path) -> Path:
    """A folder with symlinks to only bpy and numpy (bpy needs numpy) from this environment."""
    folder.mkdir()
    bpy_dir = _bpy_dir()
    site = bpy_dir.parent
    numpy_dir = Path(importlib.util.find_spec("numpy").origin).parent
    names = ["bpy", "numpy", "numpy.libs"]
    names += [p.name for p in site.glob("bpy-*.dist-info")]
    names += [p.name for p in numpy_dir.parent.glob("numpy-*.dist-info")]
    for name in names:
        src = site / name
        if src.exists():
            (folder / name).symlink_to(src)
    assert not (folder / "vtk.py").exists() and not (folder / "vtkmodules").exists()
    return folder


@extension
def test_zip_installs_and_imports_in_a_clean_blender(built, tmp_path):
    site = _isolated_site(tmp_path / "site")
    user_resources = tmp_path / "blender_user"
    user_resources.mkdir()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    script = tmp_path / "install_and_import.py"
    script.write_text(INSTALL_SCRIPT, "utf-8")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["BLENDER_USER_RESOURCES"] = str(user_resources)
    env["LABEL_VOLUMES_CACHE"] = str(out_dir / "cache")  # where the import operator converts
    cmd = [sys.executable, "-I", "-S", str(script), str(site), str(built["linux-x64"])]
    cmd += [str(user_resources), str(ROOT), str(out_dir)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=out_dir, env=env)
    lines = [line for line in result.stdout.splitlines() if line.startswith("REPORT ")]
    log = result.stdout[-3000:] + result.stderr[-3000:]
    # Checked first: a crash at interpreter exit (e.g. OpenVDB grids that crossed threads)
    # shows up as a negative return code after the report was printed.
    assert result.returncode == 0, f"exit code {result.returncode}\n{log}"
    assert len(lines) == 1, log
    report = json.loads(lines[0].removeprefix("REPORT "))

    venv_or_repo = [p for p in report["sys_path"] if p.startswith(str(ROOT))]
    assert not venv_or_repo, venv_or_repo
    assert all(report["before"].values()), report["before"]
    assert report["install"] == ["FINISHED"], log
    assert report["enabled"] and report["addon_loaded"], log
    assert Path(report["module_file"]).is_relative_to(user_resources), report["module_file"]
    # vtk is the wheel bundled in the zip, unpacked into the extensions' shared site-packages.
    assert Path(report["vtk_file"]).is_relative_to(user_resources), report["vtk_file"]
    assert Path(report["vtk_dist"]).is_relative_to(user_resources), report["vtk_dist"]
    assert report["vtk_version"] == importlib.metadata.version("vtk")
    assert report["convert_structures"] == EXPECTED_STRUCTURES
    # Only bpy and numpy may load from this environment (through the symlinks).
    site = os.path.relpath(_bpy_dir().parent.resolve(), ROOT)
    allowed = tuple(f"{site}/{name}/" for name in ("bpy", "numpy", "numpy.libs"))
    outside = [f for f in report["modules_in_repo"] if not f.startswith(allowed)]
    assert not outside, outside

    assert report["operator"], "bpy.ops.label_volumes.import_label_field is not registered"
    assert report["import"] == ["FINISHED"], log
    assert report["volumes"] == EXPECTED_STRUCTURES, report
    assert report["volumes_loaded"] == EXPECTED_STRUCTURES, report

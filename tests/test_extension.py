"""The Blender extension: manifest validity, the built zips, and an install into a clean Blender.

Every test here runs against the bpy of the interpreter running the suite (Blender 5.0 in
``.venv``, 5.2 LTS in ``.venv313``): validation and building use that version's own extension
tool, and the install goes into that version. ``make test`` covers one, ``.ci/run`` both.

The install test runs Blender (the bpy module) in a subprocess that can see nothing but the
standard library and bpy with its declared requirements (numpy, and since 5.2 ``cattrs``, which
the extension manager imports): ``python -I -S`` (no site-packages, no PYTHON* variables, no
script or working folder on ``sys.path``) plus one temporary folder holding symlinks to just
those distributions, as real Blender bundles them in its Python. So ``vtk``, ``tifffile``,
``zarr`` (with ``numcodecs``) and ``label_volumes`` can only come from the zip, which the
subprocess checks before and after installing it; there it imports the sample through the
operator and loads BrainGlobe folders and OME-Zarr label images through Load Atlas Folder.
Deselect the two slow tests with ``-m "not extension"``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import label_volumes
from label_volumes.addon import compat

from zarr_fixtures import (
    STRUCTURES,
    bg_annotation,
    multiscales,
    write_brainglobe_classic,
    write_brainglobe_v3,
    write_ome_zarr2,
    write_ome_zarr3,
)

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "blender_manifest.toml"
BUILD_SCRIPT = ROOT / ".ci" / "build_extension.py"
WHEEL_CACHE = Path(
    os.environ.get("LABEL_VOLUMES_WHEEL_CACHE", Path.home() / ".cache/label-volumes/wheels")
)
EXPECTED_STRUCTURES = 12  # labels in data/sample_colors.txt besides background
THIS_PYTHON = sys.version_info[:2]


extension = pytest.mark.extension  # deselect with -m "not extension"


def _bpy_dir() -> Path:
    try:
        return compat.bpy_package_dir()
    except LookupError:
        pytest.skip("bpy is not installed")


def _blender_ext() -> Path:
    return compat.extension_tool(_bpy_dir())


def _valid_tags() -> Path:
    return compat.extension_valid_tags(_bpy_dir())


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


def _build_module() -> ModuleType:
    """.ci/build_extension.py as a module (its wheel-selection and metadata checks)."""
    spec = importlib.util.spec_from_file_location("build_extension", BUILD_SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_manifest_bundles_the_installed_vtk_for_every_platform_and_python():
    m = _manifest()
    vtk_version = importlib.metadata.version("vtk")
    names = [Path(w).name for w in m["wheels"] if Path(w).name.startswith("vtk-")]
    assert all(w.startswith("./wheels/") for w in m["wheels"])
    assert {n.split("-")[1] for n in names} == {vtk_version}, "bundle the vtk that was tested"
    # One wheel per platform and Python: cp311 (Blender 5.0) and cp313 (5.1, 5.2).
    tags = [compat.cpython_tag(p) for p in compat.supported_pythons()]
    assert tags == ["cp311", "cp313"]
    suffix = {"linux-x64": "_x86_64.whl", "windows-x64": "-win_amd64.whl"}
    suffix["macos-arm64"] = "_arm64.whl"
    assert sorted(m["platforms"]) == sorted(suffix)
    for platform, end in suffix.items():
        for tag in tags:
            matching = [n for n in names if f"-{tag}-{tag}-" in n and n.endswith(end)]
            assert len(matching) == 1, (platform, tag, names)
    assert len(names) == len(m["platforms"]) * len(tags)


def test_manifest_bundles_the_atlas_readers_pure_wheels_once_and_compiled_ones_per_python():
    """tifffile and zarr with their dependencies, never numpy (Blender's own): pure-Python
    wheels once (Blender keeps one version of a name for every Python), numcodecs per platform
    and Python; every Python's set works on that Python's numpy (the build checks it)."""
    b = _build_module()
    m = _manifest()
    names = [Path(w).name for w in m["wheels"]]
    dists = {b.canonical(n.split("-")[0]) for n in names}
    assert dists == {
        "vtk", "tifffile", "zarr", "numcodecs", "asciitree", "fasteners", "deprecated", "wrapt"
    }  # fmt: skip
    assert "numpy" not in dists
    pure = [n for n in names if b.is_pure(n)]
    assert len({b.canonical(n.split("-")[0]) for n in pure}) == len(pure), "pure wheels once"
    compiled = [n for n in names if n.startswith("numcodecs-")]
    assert len({n.split("-")[1] for n in compiled}) == 1
    for platform in m["platforms"]:
        for python in compat.supported_pythons():
            chosen = [Path(w).name for w in b.blender_selection(m["wheels"], platform, python)]
            assert {b.canonical(n.split("-")[0]) for n in chosen} == dists, (platform, chosen)
            tag = compat.cpython_tag(python)
            for n in chosen:
                assert b.is_pure(n) or (f"-{tag}-{tag}-" in n and b.serves_platform(n, platform)), (
                    platform,
                    python,
                    n,
                )
    # The versions: zarr 2.18 (zarr 3 needs numpy 2), a tifffile without a numpy 2 requirement.
    zarr = [n for n in names if n.startswith("zarr-")]
    assert len(zarr) == 1 and zarr[0].startswith("zarr-2.18."), zarr


def _fake_wheel(folder: Path, filename: str, requires: list[str], python: str = ">=3.11") -> str:
    """A wheel file holding only its METADATA (name, version, Requires-Python, Requires-Dist)."""
    dist, version = filename.split("-")[:2]
    meta = f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n"
    meta += f"Requires-Python: {python}\n" + "".join(f"Requires-Dist: {r}\n" for r in requires)
    with zipfile.ZipFile(folder / filename, "w") as zf:
        zf.writestr(f"{dist}-{version}.dist-info/METADATA", meta)
    return f"./wheels/{filename}"


def test_the_build_refuses_a_wheel_set_that_would_break_one_blender(tmp_path):
    """Blender keeps the highest version of each name among the wheels whose tags fit: adding
    a pure-Python zarr 3 (numpy>=2) for Python 3.13 would replace zarr 2 in Blender 5.0 too."""
    b = _build_module()
    zarr2 = _fake_wheel(tmp_path, "zarr-2.18.7-py3-none-any.whl", ["numpy>=1.24", "numcodecs<0.16"])
    zarr3 = _fake_wheel(tmp_path, "zarr-3.4.2-py3-none-any.whl", ["numpy>=2", "numcodecs>=0.16"])
    codecs = {
        py: _fake_wheel(tmp_path, f"numcodecs-0.15.2-cp{py}-cp{py}-win_amd64.whl", ["numpy>=1.24"])
        for py in ("311", "313")
    }
    new_codecs = _fake_wheel(tmp_path, "numcodecs-0.17.1-cp313-cp313-win_amd64.whl", ["numpy>=2"])
    files = {w: tmp_path / Path(w).name for w in (zarr2, zarr3, *codecs.values(), new_codecs)}

    def problems(wheels: list[str], python: tuple[int, int]) -> list[str]:
        chosen = b.blender_selection(wheels, "windows-x64", python)
        return b.selection_problems(chosen, files, "windows-x64", python)

    fine = [zarr2, *codecs.values()]
    assert problems(fine, (3, 11)) == [] and problems(fine, (3, 13)) == []
    assert b.blender_selection(fine, "linux-x64", (3, 11)) == [zarr2]  # no linux numcodecs
    assert problems(fine[:1], (3, 11)) == [
        "zarr-2.18.7-py3-none-any.whl requires numcodecs<0.16: add its wheel for Python 3.11 "
        "on windows-x64"
    ]
    both = [zarr2, zarr3, *codecs.values(), new_codecs]
    assert b.blender_selection(both, "windows-x64", (3, 11)) == [codecs["311"], zarr3]
    said = problems(both, (3, 11))
    assert any("zarr-3.4.2" in p and "numpy 1.26.4" in p for p in said), said
    assert any("numcodecs>=0.16" in p and "numcodecs 0.15.2" in p for p in said), said
    assert problems(both, (3, 13)) == []
    old_python = _fake_wheel(tmp_path, "tifffile-2020.1.1-py3-none-any.whl", [], ">=3.6,<3.12")
    files[old_python] = tmp_path / Path(old_python).name
    assert problems([old_python], (3, 11)) == []
    assert problems([old_python], (3, 13)) == [
        "tifffile-2020.1.1-py3-none-any.whl requires Python >=3.6,<3.12, not Python 3.13 on "
        "windows-x64"
    ]


def test_compat_table_matches_this_blender_and_the_pins():
    """addon/compat.py's Blender -> Python table holds for the bpy running here, and its tested
    bpy per Python is what pyproject.toml pins (and what is installed)."""
    bpy = pytest.importorskip("bpy")
    assert compat.python_for_blender(bpy.app.version) == THIS_PYTHON
    assert importlib.metadata.version("bpy") == compat.TESTED_BPY[THIS_PYTHON]
    numpy_major = int(importlib.metadata.version("numpy").split(".")[0])
    assert numpy_major == (1 if THIS_PYTHON < (3, 12) else 2)
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    pins = {}
    for req in extra["optional-dependencies"]["blender"]:
        found = re.fullmatch(r"bpy==([\d.]+); python_version ([<>=]+) '(3\.\d+)'", req)
        assert found, req
        pins[found.group(2), found.group(3)] = found.group(1)
    assert pins == {("<", "3.12"): "5.0.1", (">=", "3.13"): "5.2.3"}
    assert set(compat.TESTED_BPY.values()) == set(pins.values())
    with pytest.raises(ValueError, match=r"Blender 4\.2 is not supported"):
        compat.python_for_blender((4, 2, 0))


def test_runtime_requirements_are_bpys_own_and_exclude_vtk():
    names = {n.lower() for n in compat.runtime_requirements("bpy")}
    declared = {
        re.match(r"[A-Za-z0-9._-]+", r).group(0).lower()
        for r in importlib.metadata.requires("bpy") or []
    }
    assert {"bpy", "numpy"} <= names
    assert declared <= names, declared - names
    assert "vtk" not in names and "label-volumes" not in names
    bpy_version = tuple(int(x) for x in importlib.metadata.version("bpy").split(".")[:2])
    if bpy_version >= (5, 2):
        assert "cattrs" in names  # imported by 5.2's extension manager at start-up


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


# --- set-up: each Blender's Python -------------------------------------------------------------

FIND_PYTHON = ROOT / ".ci" / "find_python"


def test_find_python_finds_this_suites_python_and_nothing_for_an_unknown_one():
    """The Makefile and .ci/run locate interpreters with .ci/find_python (PATH, then pyenv's
    versions, where a pyenv Python need not be the global one)."""
    this = f"{THIS_PYTHON[0]}.{THIS_PYTHON[1]}"
    found = subprocess.run([str(FIND_PYTHON), this], capture_output=True, text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    path = found.stdout.strip()
    version = subprocess.run(
        [path, "-c", "import sys; print(*sys.version_info[:2], sep='.')"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert version.stdout.strip() == this, (path, version.stdout, version.stderr)
    missing = subprocess.run([str(FIND_PYTHON), "3.99"], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 1 and missing.stdout == ""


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
def test_zips_hold_only_runtime_files_and_their_own_wheels(built):
    wheel_suffix = {
        "linux-x64": "_x86_64.whl",
        "windows-x64": "win_amd64.whl",
        "macos-arm64": "macosx_11_0_arm64.whl",
    }
    tags = [compat.cpython_tag(p) for p in compat.supported_pythons()]
    pure_wheels = [w for w in _manifest()["wheels"] if w.endswith("-none-any.whl")]
    assert len(pure_wheels) == 6, pure_wheels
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
        # The pure-Python wheels (tifffile, zarr and theirs) once, in every zip; vtk and
        # numcodecs once per Python, for this platform only.
        pure = [w for w in wheels if w.endswith("-none-any.whl")]
        assert pure == [w.removeprefix("./") for w in sorted(pure_wheels)], wheels
        compiled = sorted(set(wheels) - set(pure))
        for dist in ("numcodecs", "vtk"):
            ours = [w for w in compiled if w.startswith(f"wheels/{dist}-")]
            assert len(ours) == len(tags), wheels
            for wheel, tag in zip(ours, tags, strict=True):
                assert f"-{tag}-{tag}-" in wheel and wheel.endswith(wheel_suffix[platform]), ours
        assert len(compiled) == 2 * len(tags), compiled
        assert not any(w.startswith("wheels/numpy-") for w in wheels), wheels
        assert manifest["build"]["generated"]["platforms"] == [platform]
        assert sorted(manifest["build"]["generated"]["wheels"]) == [f"./{w}" for w in wheels]
        result = _run_ext("validate", "--valid-tags", str(_valid_tags()), str(path))
        assert result.returncode == 0, result.stdout + result.stderr


# --- installing into a clean Blender ------------------------------------------------------------

# Runs under `python -I -S` with argv: site_dir zip foreign_zip user_resources repo out_dir
# atlases (JSON: name -> a BrainGlobe or OME-Zarr folder for Load Atlas Folder).
INSTALL_SCRIPT = r"""
import json, os, sys, time

site_dir, zip_path, foreign_zip, user_resources, repo, out_dir, atlases = sys.argv[1:8]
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
item_label = __import__(name + ".addon.tree", fromlist=["item_label"]).item_label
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


def _top_level_entries(dist: importlib.metadata.Distribution) -> set[str]:
    """The names a distribution installs directly into site-packages (packages, modules,
    its .dist-info and .libs folders), from its RECORD."""
    return {
        f.parts[0]
        for f in dist.files or []
        if f.parts and f.parts[0] not in ("..", "__pycache__") and len(f.parts[0]) > 0
    }


def _isolated_site(folder: Path) -> tuple[Path, set[str]]:
    """A folder with symlinks to only bpy and the distributions it requires (numpy; since 5.2
    also cattrs, which its extension manager imports at start-up), as real Blender bundles
    them in its Python. Returns the folder and the linked names."""
    folder.mkdir()
    site = _bpy_dir().parent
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


def _foreign_python_zip(folder: Path) -> Path:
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
    result = _run_ext("build", "--source-dir", str(src), "--output-dir", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    (built,) = out.glob("*.zip")
    return built


@extension
def test_zip_installs_and_imports_in_a_clean_blender(built, tmp_path):
    site, linked = _isolated_site(tmp_path / "site")
    foreign = _foreign_python_zip(tmp_path / "foreign")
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
    cmd = [sys.executable, "-I", "-S", str(script), str(site), str(built["linux-x64"])]
    cmd += [str(foreign), str(user_resources), str(ROOT), str(out_dir)]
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

    # The Blender of this suite, on its own Python and numpy.
    assert tuple(report["python"]) == THIS_PYTHON
    assert compat.python_for_blender(tuple(report["blender"])) == THIS_PYTHON
    assert report["numpy"] == importlib.metadata.version("numpy")

    venv_or_repo = [p for p in report["sys_path"] if p.startswith(str(ROOT))]
    assert not venv_or_repo, venv_or_repo
    assert all(report["before"].values()), report["before"]

    # The probe built for Python 3.99 was refused with Blender's own reason.
    this = f"{THIS_PYTHON[0]}.{THIS_PYTHON[1]}"
    reason = f"This Python version ({this}) isn't compatible with (3.99)"
    assert reason in (report["foreign_error"] or ""), report["foreign_error"]
    assert not report["foreign_enabled"] and report["foreign_wheel_missing"], report

    assert report["install"] == ["FINISHED"], log
    assert report["enabled"] and report["addon_loaded"], log
    assert Path(report["module_file"]).is_relative_to(user_resources), report["module_file"]
    # vtk is the zip's wheel for this Python (and only that one), unpacked into the extensions'
    # shared site-packages.
    assert Path(report["vtk_file"]).is_relative_to(user_resources), report["vtk_file"]
    assert Path(report["vtk_dist"]).is_relative_to(user_resources), report["vtk_dist"]
    assert f"/python{this}/site-packages/" in report["vtk_file"], report["vtk_file"]
    tag = compat.cpython_tag(THIS_PYTHON)
    assert f"{tag}-{tag}-manylinux_2_17_x86_64" in report["vtk_wheel_tags"], report
    assert report["vtk_dists"] == [f"vtk-{importlib.metadata.version('vtk')}.dist-info"]
    assert report["vtk_version"] == importlib.metadata.version("vtk")
    assert report["convert_structures"] == EXPECTED_STRUCTURES
    # Only bpy and its requirements may load from this environment (through the symlinks).
    site_rel = os.path.relpath(_bpy_dir().parent.resolve(), ROOT)
    allowed = tuple(f"{site_rel}/{name}" for name in linked)
    outside = [f for f in report["modules_in_repo"] if not f.startswith(allowed)]
    assert not outside, outside

    assert report["operator"], "bpy.ops.label_volumes.import_label_field is not registered"
    assert report["import"] == ["FINISHED"], log
    assert report["volumes"] == EXPECTED_STRUCTURES, report
    assert report["volumes_loaded"] == EXPECTED_STRUCTURES, report

    # tifffile, zarr and numcodecs came from the zip's wheels (the ones for this Python), not
    # from this environment, and read a BrainGlobe folder of each layout and an OME-Zarr label
    # image of each Zarr format through Load Atlas Folder.
    bundled = {
        Path(w).name.split("-")[0]: Path(w).name.split("-")[1] for w in _manifest()["wheels"]
    }
    for dist, found in report["readers"].items():
        assert Path(found["file"]).is_relative_to(user_resources), found
        assert f"/python{this}/site-packages/" in found["file"], found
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

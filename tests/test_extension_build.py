"""The Blender extension's manifest and build: the manifest, the build's wheel selection, the
Blender -> Python table and its generations, validation with Blender's tags, finding each
Blender's Python, and the built zips (one per platform and generation): what they hold and
which Blender each is offered to.

Every test here runs against the bpy of the interpreter running the suite (Blender 5.0 in
``.venv``, 5.2 LTS in ``.venv313``): validation and building use that version's own extension
tool. ``make test`` covers one, ``.ci/run`` both. Installing a built zip into a clean Blender is
in test_extension_install.py (both files share one build per session: extension_helpers.built_zips).
Deselect the slow test with ``-m "not extension"``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import subprocess
import tomllib
import zipfile
from pathlib import Path
from types import ModuleType

import pytest
from extension_helpers import (
    BUILD_SCRIPT,
    MANIFEST,
    THIS_PYTHON,
    WHEEL_CACHE,
    bpy_dir,
    built_zips,
    extension_manifest,
    extension_tool_module,
    run_extension_tool,
    zip_manifest,
)

import label_volumes
from label_volumes.addon import compat

from helpers import ROOT

extension = pytest.mark.extension  # deselect with -m "not extension"
#: The end of each platform's compiled wheel names.
WHEEL_SUFFIX = {
    "linux-x64": "_x86_64.whl",
    "windows-x64": "-win_amd64.whl",
    "macos-arm64": "-macosx_11_0_arm64.whl",
}


def _valid_tags() -> Path:
    return compat.extension_valid_tags(bpy_dir())


# --- the manifest -------------------------------------------------------------------------------


def test_manifest_matches_the_package():
    m = extension_manifest()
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
    m = extension_manifest()
    vtk_version = importlib.metadata.version("vtk")
    names = [Path(w).name for w in m["wheels"] if Path(w).name.startswith("vtk-")]
    assert all(w.startswith("./wheels/") for w in m["wheels"])
    assert {n.split("-")[1] for n in names} == {vtk_version}, "bundle the vtk that was tested"
    # One wheel per platform and Python: cp311 (Blender 5.0) and cp313 (5.1, 5.2).
    tags = [compat.cpython_tag(p) for p in compat.supported_pythons()]
    assert tags == ["cp311", "cp313"]
    assert sorted(m["platforms"]) == sorted(WHEEL_SUFFIX)
    for platform, end in WHEEL_SUFFIX.items():
        for tag in tags:
            matching = [n for n in names if f"-{tag}-{tag}-" in n and n.endswith(end)]
            assert len(matching) == 1, (platform, tag, names)
    assert len(names) == len(m["platforms"]) * len(tags)


def test_manifest_bundles_the_atlas_readers_pure_wheels_once_and_compiled_ones_per_python():
    """tifffile and zarr with their dependencies, never numpy (Blender's own): pure-Python
    wheels once (Blender keeps one version of a name for every Python), numcodecs per platform
    and Python; every Python's set works on that Python's numpy (the build checks it)."""
    b = _build_module()
    m = extension_manifest()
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
    result = run_extension_tool("validate", "--valid-tags", str(_valid_tags()), str(ROOT))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success" in result.stdout


def test_tag_validation_is_really_applied(tmp_path):
    """Guards the test above: a tag Blender does not know must fail with --valid-tags."""
    (tmp_path / "__init__.py").write_text("")
    text = MANIFEST.read_text("utf-8")
    (tmp_path / "blender_manifest.toml").write_text(
        text.replace("tags = [", 'tags = ["No Such Tag", ', 1), "utf-8"
    )
    result = run_extension_tool("validate", "--valid-tags", str(_valid_tags()), str(tmp_path))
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


# --- the built zips: one per platform and Blender generation ----------------------------------

#: Blender generation, as the zip names say it -> (its Python, blender_version_min, _max). Blender
#: skips an extension when its version is at least blender_version_max (exclusive): 5.0.x gets
#: the first, 5.1 and later the second.
GENERATIONS = {"5.0": ((3, 11), "5.0.0", "5.1.0"), "5.1_and_later": ((3, 13), "5.1.0", None)}


def test_generations_follow_the_compat_table():
    """Consecutive Blender versions embedding one Python make a generation; each closed one ends
    where the next begins, the newest is open."""
    b = _build_module()

    def said(table: dict) -> list[tuple]:
        """Each generation of ``table``: (label, Python, blender_version_min, _max)."""
        gens = b.blender_generations(table)
        return [(g.label, g.python, g.version_min, g.version_max) for g in gens]

    assert said(compat.BLENDER_PYTHON) == [(k, *v) for k, v in GENERATIONS.items()]
    table = {(5, 3): (3, 14), (5, 0): (3, 11), (5, 2): (3, 13), (5, 1): (3, 11)}
    assert said(table) == [
        ("5.0_to_5.1", (3, 11), "5.0.0", "5.2.0"),
        ("5.2", (3, 13), "5.2.0", "5.3.0"),
        ("5.3_and_later", (3, 14), "5.3.0", None),
    ]


def test_the_build_refuses_a_version_range_of_its_own_in_the_manifest():
    """The build writes each zip's range from addon/compat.py; the manifest's minimum must be
    the oldest Blender there, and a maximum of its own would be overwritten: both refused."""
    b = _build_module()
    gens = b.blender_generations(compat.BLENDER_PYTHON)
    text = MANIFEST.read_text("utf-8")
    line = 'blender_version_min = "5.0.0"'
    assert text.count(line) == 1
    with pytest.raises(SystemExit, match=r"^blender_manifest\.toml sets blender_version_max"):
        b.generation_manifests(text.replace(line, line + '\nblender_version_max = "5.3.0"'), gens)
    with pytest.raises(SystemExit, match=r"blender_version_min 4\.2\.0 .* 5\.0\.0"):
        b.generation_manifests(text.replace(line, 'blender_version_min = "4.2.0"'), gens)


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[tuple[str, str], Path]:
    """Every zip, built once per test session (extension_helpers.built_zips)."""
    return built_zips(tmp_path_factory)


RUNTIME_TOP = {"__init__.py", "__main__.py", "cli.py", "api.py", "blender_manifest.toml", "LICENSE"}
RUNTIME_DIRS = {"convert", "addon", "wheels"}


@extension
def test_one_zip_per_platform_and_blender_generation_named_after_both(built):
    m = extension_manifest()
    stem = f"{m['id']}-{m['version']}"
    assert sorted(p.name for p in built.values()) == sorted(
        f"{stem}-blender{gen}-{platform.replace('-', '_')}.zip"
        for gen in GENERATIONS
        for platform in m["platforms"]
    )
    assert built["5.0", "linux-x64"].name == "label_volumes-0.1.0-blender5.0-linux_x64.zip"


def _check_zip_files(path: Path, platform: str, python: tuple[int, int]) -> list[str]:
    """Only run-time files, every source, and exactly this platform's and Python's wheels, each
    whole (as big as the downloaded file); the zip no bigger than its wheels and 2 MB of source.
    Returns its wheels."""
    sources = {f"{d}/{p.name}" for d in ("convert", "addon") for p in (ROOT / d).glob("*.py")}
    sources |= RUNTIME_TOP - {"blender_manifest.toml"}
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None
        infos = {i.filename: i for i in zf.infolist()}
    names = set(infos)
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
    # The pure-Python wheels (tifffile, zarr and theirs) in every zip; vtk and numcodecs once,
    # for this platform and this generation's Python only.
    pure = sorted(w for w in extension_manifest()["wheels"] if w.endswith("-none-any.whl"))
    assert len(pure) == 6 and [w for w in wheels if w.endswith("-none-any.whl")] == [
        w.removeprefix("./") for w in pure
    ], wheels
    tag = compat.cpython_tag(python)
    compiled = [w for w in wheels if not w.endswith("-none-any.whl")]
    assert [w.split("-")[0] for w in compiled] == ["wheels/numcodecs", "wheels/vtk"], wheels
    for wheel in compiled:
        assert f"-{tag}-{tag}-" in wheel and wheel.endswith(WHEEL_SUFFIX[platform]), (path, wheel)
    for wheel in wheels:
        assert infos[wheel].file_size == (WHEEL_CACHE / Path(wheel).name).stat().st_size, wheel
    wheel_bytes = sum(infos[w].compress_size for w in wheels)
    assert path.stat().st_size < wheel_bytes + 2e6, (path.name, path.stat().st_size, wheel_bytes)
    return wheels


@extension
def test_each_zip_holds_its_generations_wheels_and_version_range(built):
    for (gen, platform), path in built.items():
        python, version_min, version_max = GENERATIONS[gen]
        wheels = _check_zip_files(path, platform, python)
        manifest = zip_manifest(path)
        assert manifest["blender_version_min"] == version_min, path.name
        assert manifest.get("blender_version_max") == version_max, path.name
        # Blender takes the wheels to install from [build.generated] (the tool writes it).
        assert manifest["build"]["generated"]["platforms"] == [platform]
        assert sorted(manifest["build"]["generated"]["wheels"]) == [f"./{w}" for w in wheels]
        result = run_extension_tool("validate", "--valid-tags", str(_valid_tags()), str(path))
        assert result.returncode == 0, result.stdout + result.stderr
        assert "Success" in result.stdout, result.stdout


@extension
def test_blender_offers_each_zip_to_its_own_generation_only(built):
    """Decided by the extension manager's own rule (the tool's repository_filter_skip), by the
    version range alone and with the Python versions it reads off the wheels' names: 5.0.x
    takes the 5.0 zip; 5.1.0 (blender_version_max is exclusive) and later the other."""
    tool = extension_tool_module()
    versions = [(4, 5, 0), (5, 0, 0), (5, 0, 1), (5, 0, 99), (5, 1, 0), (5, 2, 3), (5, 3, 0)]
    want = {"5.0": versions[1:4], "5.1_and_later": versions[4:]}
    for (gen, platform), path in built.items():
        manifest = zip_manifest(path)
        tool.pkg_manifest_dict_apply_build_generated_table(manifest)
        found = tool.python_versions_from_wheels(manifest["wheels"])
        manifest["python_versions"] = [".".join(map(str, v)) for v in sorted(found)]
        for by_python in (False, True):
            offered, errors = [], []
            for blender in versions:
                python = compat.BLENDER_PYTHON.get(
                    blender[:2], (3, 11) if blender < (5,) else (3, 13)
                )
                skipped = tool.repository_filter_skip(
                    manifest,
                    filter_blender_version=blender,
                    filter_platform=platform,
                    filter_python_version=(*python, 0) if by_python else (0, 0, 0),
                    skip_message_fn=None,
                    error_fn=errors.append,
                )
                offered += [] if skipped else [blender]
            assert not errors and offered == want[gen], (path.name, by_python, offered, errors)

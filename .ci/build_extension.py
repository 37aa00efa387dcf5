"""Build the Blender extension zips: ``dist/label_volumes-<version>-<platform>.zip``.

Run with the project's interpreter (``make extension`` does): ``.venv/bin/python
.ci/build_extension.py [--output-dir dist] [--cache DIR]``.

1. Every wheel listed in ``blender_manifest.toml`` (the one list: vtk, one per platform and
   Python, cp311 for Blender 5.0 and cp313 for 5.1 and 5.2; the atlas readers tifffile and zarr
   with their dependencies, pure-Python wheels once and compiled ones per platform and Python)
   is downloaded once with ``pip download --no-deps --only-binary=:all: --platform ...
   --python-version 3.X`` (``--platform any`` for pure-Python wheels) into the cache (default
   ``~/.cache/label-volumes/wheels``) and hard-linked (or copied) into ``./wheels/``
   (gitignored), where the manifest points.
2. The bundled vtk must be the vtk installed here (the one the tests ran against), and every
   platform needs a wheel for every Python in ``addon/compat.py``: a mismatch stops the build
   and says which manifest lines to change. Then, for every platform and Python, the wheels
   Blender would install are worked out as Blender does (the wheels whose tags fit, then of
   each name only the highest version: so one version of a pure-Python wheel serves both
   Pythons), and each one's ``Requires-Python``, its numpy requirement (against the numpy that
   Blender ships, ``BLENDER_NUMPY``) and its other requirements (met by a wheel in that set)
   are checked from its METADATA. numpy itself is never bundled.
3. ``blender_ext.py build --split-platforms`` (the extension tool shipped in this interpreter's
   bpy wheel; 5.0's and 5.2's take the same flags) writes one zip per platform, each holding
   only its own platform's wheels. Blender installs the one matching its Python.
4. Every zip is checked: only run-time files (``ALLOWED_TOP``) and exactly its platform's wheels.

Adding a platform: add it to ``platforms`` and its wheels to ``wheels`` in the manifest (the
file names as on PyPI, e.g. ``vtk-<ver>-cp313-cp313-win_amd64.whl`` and
``numcodecs-<ver>-cp313-cp313-win_amd64.whl``); this script fetches them. Adding a dependency:
list its wheel file names the same way (a pure-Python ``-py3-none-any.whl`` once); the check
in step 2 names any requirement still missing.
"""

from __future__ import annotations

import argparse
import email.parser
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from email.message import Message
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

from label_volumes.addon.compat import (
    bpy_package_dir,
    cpython_tag,
    extension_tool,
    supported_pythons,
)

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CACHE = Path.home() / ".cache" / "label-volumes" / "wheels"

# Top-level entries a built zip may contain; anything else is a packaging mistake.
ALLOWED_TOP = {"__init__.py", "__main__.py", "cli.py", "blender_manifest.toml", "LICENSE"}
ALLOWED_DIRS = {"convert", "addon", "wheels"}

# Wheel platform tag prefix -> Blender platform prefix (as blender_ext.py maps them).
_SYSTEMS = {"manylinux": "linux", "musllinux": "linux", "linux": "linux", "win": "windows"}
_SYSTEMS_MAC = "macosx"
_MACHINES = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "arm64": "arm64"}

# Distributions whose bundled version must equal the one installed here, because the whole suite
# runs against it. The atlas readers' wheels are checked from their metadata instead (one version
# of a pure-Python wheel must serve both Pythons, see blender_selection), and the install test
# converts a BrainGlobe folder and an OME-Zarr image with them in each Blender.
MUST_MATCH_INSTALLED = ("vtk",)

# Blender ships numpy (never bundle it): the versions a bundled wheel's numpy requirement must
# admit, per Python. Blender 5.0 ships 1.26.4 (bpy 5.0.1 requires numpy>=1.26,<2); bpy 5.2.3
# requires numpy>=2.2,<3 and .venv313 tests with 2.5.5.
BLENDER_NUMPY: dict[tuple[int, int], tuple[str, ...]] = {
    (3, 11): ("1.26.4",),
    (3, 13): ("2.2.0", "2.5.5"),
}
PROVIDED_BY_BLENDER = ("numpy",)

# Declared requirements that are left out on purpose: (distribution, requirement) -> why.
NOT_NEEDED: dict[tuple[str, str], str] = {
    ("vtk", "matplotlib"): "only vtk's matplotlib text rendering uses it; the converter does not",
}

# Blender platform -> the environment markers a requirement is evaluated with there.
_MARKERS = {
    "linux": {"sys_platform": "linux", "platform_system": "Linux", "os_name": "posix"},
    "windows": {"sys_platform": "win32", "platform_system": "Windows", "os_name": "nt"},
    "macos": {"sys_platform": "darwin", "platform_system": "Darwin", "os_name": "posix"},
}
_MARKER_MACHINES = {"linux-x64": "x86_64", "windows-x64": "AMD64", "macos-arm64": "arm64"}


def blender_ext_script() -> Path:
    """The extension tool inside the installed bpy wheel."""
    try:
        return extension_tool(bpy_package_dir())
    except LookupError as exc:
        raise SystemExit(f"{exc} (make sets up .venv with bpy; see README)") from exc


def wheel_tags(filename: str) -> tuple[str, str, str, list[str]]:
    """(distribution, version, python tag, platform tags) of a wheel file name."""
    parts = filename.removesuffix(".whl").split("-")
    if len(parts) not in (5, 6):
        raise SystemExit(f"not a wheel file name: {filename}")
    return parts[0], parts[1], parts[-3], parts[-1].split(".")


def blender_platforms(platform_tag: str) -> set[str]:
    """Blender platforms (``linux-x64`` ...) a single wheel platform tag serves."""
    head, _, tail = platform_tag.partition("_")
    if head == _SYSTEMS_MAC:
        system = "macos"
    else:
        system = next((v for k, v in _SYSTEMS.items() if head.rstrip("0123456789") == k), head)
    if tail.endswith("universal2"):
        return {f"{system}-x64", f"{system}-arm64"}
    machine = next((v for k, v in _MACHINES.items() if tail.endswith(k)), tail)
    return {f"{system}-{machine}"}


def is_pure(filename: str) -> bool:
    """Whether a wheel is platform independent (platform tag ``any``)."""
    return "any" in wheel_tags(filename)[3]


def serves_platform(filename: str, platform: str) -> bool:
    """Whether Blender installs the wheel on ``platform`` (``any`` serves every platform)."""
    return is_pure(filename) or platform in wheel_platforms(filename)


def wheel_platforms(filename: str) -> set[str]:
    """Blender platforms a compiled wheel serves (empty for a pure-Python wheel)."""
    out: set[str] = set()
    for tag in wheel_tags(filename)[3]:
        if tag != "any":
            out |= blender_platforms(tag)
    return out


def serves_python(filename: str, python: tuple[int, int]) -> bool:
    """Whether Blender running CPython ``python`` installs the wheel, as its extension manager
    decides from the python tag: ``cp313`` only on 3.13, ``py3`` (or ``py2.py3``) on any 3.x."""
    for tag in wheel_tags(filename)[2].split("."):
        found = re.fullmatch(r"(?:cp|py)(\d)(\d*)", tag)
        if found is None:
            raise SystemExit(f"unexpected python tag {tag!r} in {filename}")
        major, minor = int(found.group(1)), found.group(2)
        if major == python[0] and (not minor or int(minor) == python[1]):
            return True
    return False


def canonical(name: str) -> str:
    """A distribution name as PyPI compares them (``Deprecated`` -> ``deprecated``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def blender_selection(wheels: list[str], platform: str, python: tuple[int, int]) -> list[str]:
    """The wheels Blender installs from ``wheels`` on ``platform`` under ``python``: those whose
    tags fit, then of each distribution only the highest version (its extension manager keeps
    one wheel per name), so two pure-Python versions of one name cannot serve two Pythons."""
    best: dict[str, str] = {}
    for wheel in wheels:
        name = Path(wheel).name
        if not (serves_platform(name, platform) and serves_python(name, python)):
            continue
        dist, version, _, _ = wheel_tags(name)
        kept = best.get(canonical(dist))
        if kept is None or Version(wheel_tags(Path(kept).name)[1]) < Version(version):
            best[canonical(dist)] = wheel
    return sorted(best.values())


def wheel_metadata(path: Path) -> Message:
    """The METADATA of a wheel file."""
    with zipfile.ZipFile(path) as zf:
        (meta,) = (n for n in zf.namelist() if re.fullmatch(r"[^/]+\.dist-info/METADATA", n))
        return email.parser.BytesParser().parsebytes(zf.read(meta))


def marker_environment(platform: str, python: tuple[int, int]) -> dict[str, str]:
    """Environment markers of Blender's CPython ``python`` on ``platform``."""
    env = dict(default_environment())
    env.update(_MARKERS[platform.partition("-")[0]])
    env["platform_machine"] = _MARKER_MACHINES.get(platform, platform.partition("-")[2])
    env.update(implementation_name="cpython", platform_python_implementation="CPython")
    env["python_version"] = f"{python[0]}.{python[1]}"
    env["python_full_version"] = env["implementation_version"] = f"{python[0]}.{python[1]}.0"
    env["extra"] = ""
    return env


def selection_problems(
    selected: list[str], files: dict[str, Path], platform: str, python: tuple[int, int]
) -> list[str]:
    """What keeps the wheels Blender would install on ``platform`` under ``python`` from working:
    a Requires-Python that excludes it, a numpy requirement Blender's numpy does not meet, a
    requirement no selected wheel meets, or a bundled numpy. Empty when fine."""
    where = f"Python {python[0]}.{python[1]} on {platform}"
    env = marker_environment(platform, python)
    versions = {}
    for wheel in selected:
        dist, version, _, _ = wheel_tags(Path(wheel).name)
        versions[canonical(dist)] = version
    problems = []
    for wheel in selected:
        name = Path(wheel).name
        dist = canonical(wheel_tags(name)[0])
        if dist in PROVIDED_BY_BLENDER:
            problems.append(f"{name}: Blender ships {dist}, do not bundle it")
        meta = wheel_metadata(files[wheel])
        requires_python = meta.get("Requires-Python")
        full = env["python_full_version"]
        if requires_python and not SpecifierSet(requires_python).contains(full):
            problems.append(f"{name} requires Python {requires_python}, not {where}")
        for line in meta.get_all("Requires-Dist") or []:
            req = Requirement(line)
            if req.marker is not None and not req.marker.evaluate(env):
                continue
            needed = canonical(req.name)
            if (dist, needed) in NOT_NEEDED:
                continue
            if needed == "numpy":
                bad = [v for v in BLENDER_NUMPY[python] if not req.specifier.contains(v)]
                if bad:
                    problems.append(
                        f"{name} requires {req}, which Blender's numpy {', '.join(bad)} "
                        f"({where}) does not meet"
                    )
            elif needed not in versions:
                problems.append(f"{name} requires {req}: add its wheel for {where}")
            elif not req.specifier.contains(versions[needed], prereleases=True):
                problems.append(
                    f"{name} requires {req}, but Blender would install {needed} "
                    f"{versions[needed]} for {where}"
                )
    return problems


def fetch_wheel(filename: str, cache: Path) -> Path:
    """Download ``filename`` from the package index into ``cache`` unless already there."""
    target = cache / filename
    if target.is_file() and zipfile.is_zipfile(target):
        return target
    dist, version, py_tag, platforms = wheel_tags(filename)
    if py_tag.startswith("cp3"):
        py_version = f"3.{py_tag[3:]}"
    elif "py3" in py_tag.split(".") and platforms == ["any"]:
        oldest = supported_pythons()[0]  # a pure-Python wheel: any supported Python finds it
        py_version = f"{oldest[0]}.{oldest[1]}"
    else:
        raise SystemExit(f"unexpected python tag in {filename}")
    cache.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", f"{dist}=={version}", "--no-deps"]
    cmd += ["--only-binary=:all:", "--python-version", py_version, "-d", str(cache)]
    for tag in platforms:
        cmd += ["--platform", tag]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    if not target.is_file():
        got = sorted(p.name for p in cache.glob(f"{dist}-{version}-*.whl"))
        raise SystemExit(f"pip did not produce {filename}; the cache holds {got}")
    return target


def link_into(src: Path, dst: Path) -> None:
    """Hard-link ``src`` to ``dst`` (copy across file systems), replacing ``dst`` atomically."""
    if dst.is_file() and not dst.is_symlink() and os.path.samefile(src, dst):
        return
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def check_zip(path: Path, platform: str, wheels: list[str]) -> list[str]:
    """Problems with one built zip (empty when fine)."""
    problems = []
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    for name in names:
        top, sep, _ = name.partition("/")
        if (sep and top not in ALLOWED_DIRS) or (not sep and top not in ALLOWED_TOP):
            problems.append(f"{path.name}: unexpected {name}")
        if "__pycache__" in name or name.endswith(".pyc"):
            problems.append(f"{path.name}: unexpected {name}")
    got = sorted(n for n in names if n.startswith("wheels/"))
    want = sorted(w.removeprefix("./") for w in wheels if serves_platform(Path(w).name, platform))
    if got != want:
        problems.append(f"{path.name}: wheels {got}, expected {want}")
    for required in ("__init__.py", "blender_manifest.toml", "convert/__init__.py"):
        if required not in names:
            problems.append(f"{path.name}: missing {required}")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="wheel download cache")
    ap.add_argument("--source-dir", type=Path, default=ROOT)
    args = ap.parse_args(argv)
    source: Path = args.source_dir.resolve()
    started = time.perf_counter()

    manifest = tomllib.loads((source / "blender_manifest.toml").read_text("utf-8"))
    wheels: list[str] = manifest.get("wheels", [])
    platforms: list[str] = manifest.get("platforms", [])

    pyproject = source / "pyproject.toml"
    if pyproject.is_file():
        project_version = tomllib.loads(pyproject.read_text("utf-8"))["project"]["version"]
        if project_version != manifest["version"]:
            raise SystemExit(
                f"blender_manifest.toml version {manifest['version']} != pyproject.toml "
                f"version {project_version}"
            )

    for wheel in wheels:
        dist, version, _, _ = wheel_tags(Path(wheel).name)
        if canonical(dist) not in MUST_MATCH_INSTALLED:
            continue
        try:
            installed = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            raise SystemExit(
                f"blender_manifest.toml bundles {dist} {version} but this environment has "
                f"{installed}: change the version in its `wheels` file names (and check the "
                "files exist on PyPI) so the extension ships what the tests ran against"
            )
    for wheel in wheels:
        if not any(serves_platform(Path(wheel).name, p) for p in platforms):
            raise SystemExit(f"{wheel} serves none of the manifest platforms {platforms}")
    for platform in platforms:
        for python in supported_pythons():
            tag = cpython_tag(python)
            if not any(
                platform in wheel_platforms(Path(w).name) and wheel_tags(Path(w).name)[2] == tag
                for w in wheels
            ):
                raise SystemExit(
                    f"no {tag} wheel in blender_manifest.toml for platform {platform} "
                    f"(Python {python[0]}.{python[1]}, see addon/compat.py)"
                )

    cache: Path = args.cache.expanduser().resolve()
    files: dict[str, Path] = {}
    for wheel in wheels:
        dst = source / wheel
        dst.parent.mkdir(parents=True, exist_ok=True)
        link_into(fetch_wheel(dst.name, cache), dst)
        files[wheel] = dst
    fetched = time.perf_counter()
    problems = []
    for platform in platforms:
        for python in supported_pythons():
            selected = blender_selection(wheels, platform, python)
            problems += selection_problems(selected, files, platform, python)
    if problems:
        print("blender_manifest.toml `wheels`:\n" + "\n".join(problems), file=sys.stderr)
        return 1

    out: Path = args.output_dir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, str(blender_ext_script()), "build", "--source-dir", str(source)]
    cmd += ["--output-dir", str(out)]
    if platforms:
        cmd.append("--split-platforms")
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)

    stem = f"{manifest['id']}-{manifest['version']}"
    zips = [out / f"{stem}-{p.replace('-', '_')}.zip" for p in platforms] or [out / f"{stem}.zip"]
    problems = []
    for path, platform in zip(zips, platforms or [""], strict=True):
        if not path.is_file():
            problems.append(f"not built: {path}")
        elif platform:
            problems += check_zip(path, platform, wheels)
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 1
    for path in zips:
        print(f"{path}: {path.stat().st_size / 1e6:.1f} MB")
    done = time.perf_counter()
    print(f"wheels {fetched - started:.1f} s, build + check {done - fetched:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Build the Blender extension zips: ``dist/label_volumes-<version>-<platform>.zip``.

Run with the project's interpreter (``make extension`` does): ``.venv/bin/python
.ci/build_extension.py [--output-dir dist] [--cache DIR]``.

1. Every wheel listed in ``blender_manifest.toml`` (vtk, one per platform and Python: cp311 for
   Blender 5.0, cp313 for 5.1 and 5.2) is downloaded once with ``pip download --no-deps
   --only-binary=:all: --platform ... --python-version 3.X`` into the cache (default
   ``~/.cache/label-volumes/wheels``) and hard-linked (or copied) into ``./wheels/``
   (gitignored), where the manifest points.
2. The bundled vtk must be the vtk installed here (the one the tests ran against), and every
   platform needs a wheel for every Python in ``addon/compat.py``: a mismatch stops the build
   and says which manifest lines to change.
3. ``blender_ext.py build --split-platforms`` (the extension tool shipped in this interpreter's
   bpy wheel; 5.0's and 5.2's take the same flags) writes one zip per platform, each holding
   only its own platform's wheels. Blender installs the one matching its Python.
4. Every zip is checked: only run-time files (``ALLOWED_TOP``) and exactly its platform's wheels.

Adding a platform: add it to ``platforms`` and its wheels to ``wheels`` in the manifest (the
file names as on PyPI, e.g. ``vtk-<ver>-cp313-cp313-win_amd64.whl``); this script fetches them.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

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


def wheel_platforms(filename: str) -> set[str]:
    out: set[str] = set()
    for tag in wheel_tags(filename)[3]:
        out |= blender_platforms(tag)
    return out


def fetch_wheel(filename: str, cache: Path) -> Path:
    """Download ``filename`` from the package index into ``cache`` unless already there."""
    target = cache / filename
    if target.is_file() and zipfile.is_zipfile(target):
        return target
    dist, version, py_tag, platforms = wheel_tags(filename)
    if not py_tag.startswith("cp3"):
        raise SystemExit(f"unexpected python tag in {filename}")
    py_version = f"3.{py_tag[3:]}"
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
    want = sorted(w.removeprefix("./") for w in wheels if platform in wheel_platforms(w))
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
        if not wheel_platforms(Path(wheel).name) & set(platforms):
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
    for wheel in wheels:
        dst = source / wheel
        dst.parent.mkdir(parents=True, exist_ok=True)
        link_into(fetch_wheel(dst.name, cache), dst)
    fetched = time.perf_counter()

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

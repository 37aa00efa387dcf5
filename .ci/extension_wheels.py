"""The bundled wheels as Blender sees them, for .ci/build_extension.py (steps 2 and 3 of its
docstring): what a wheel file name says (distribution, version, tags), which Blender platforms and
Pythons a wheel serves, the set Blender's extension manager would install on one platform under
one Python, and what in that set's METADATA would keep it from working there; and the Blender
generations the zips are split by (consecutive Blender versions embedding one Python), with each
generation's manifest: its version range and only its Python's wheels.
"""

from __future__ import annotations

import email.parser
import re
import tomllib
import zipfile
from dataclasses import dataclass
from email.message import Message
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

# Wheel platform tag prefix -> Blender platform prefix (as blender_ext.py maps them).
_SYSTEMS = {"manylinux": "linux", "musllinux": "linux", "linux": "linux", "win": "windows"}
_SYSTEMS_MAC = "macosx"
_MACHINES = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "arm64": "arm64"}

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


@dataclass(frozen=True)
class Generation:
    """Consecutive Blender versions (major, minor) that embed one CPython: one zip per platform
    serves them, with only that Python's wheels."""

    python: tuple[int, int]
    first: tuple[int, int]
    last: tuple[int, int]
    following: tuple[int, int] | None  # the next generation's first Blender; None: the newest

    @property
    def version_min(self) -> str:
        """``blender_version_min``: the first Blender of the generation."""
        return f"{self.first[0]}.{self.first[1]}.0"

    @property
    def version_max(self) -> str | None:
        """``blender_version_max``, exclusive (Blender skips an extension when its version is at
        least this: blender_ext.py, repository_filter_skip): the next generation's first Blender.
        None for the newest generation, which is open-ended."""
        if self.following is None:
            return None
        return f"{self.following[0]}.{self.following[1]}.0"

    @property
    def label(self) -> str:
        """The generation as zip names say it: ``5.0``, ``5.0_to_5.1``, ``5.1_and_later``."""
        first = f"{self.first[0]}.{self.first[1]}"
        if self.following is None:
            return f"{first}_and_later"
        last = f"{self.last[0]}.{self.last[1]}"
        return first if last == first else f"{first}_to_{last}"


def blender_generations(table: dict[tuple[int, int], tuple[int, int]]) -> list[Generation]:
    """The generations of a Blender -> Python table (addon/compat.py ``BLENDER_PYTHON``), oldest
    first: each run of consecutive Blender versions with the same Python."""
    runs: list[list[tuple[int, int]]] = []
    for blender in sorted(table):
        if runs and table[runs[-1][-1]] == table[blender]:
            runs[-1].append(blender)
        else:
            runs.append([blender])
    return [
        Generation(table[run[0]], run[0], run[-1], runs[i + 1][0] if i + 1 < len(runs) else None)
        for i, run in enumerate(runs)
    ]


_VERSION_MIN_LINE = re.compile(r'^blender_version_min = "[^"\n]*"[ \t]*$', re.MULTILINE)
_WHEEL_LINE = re.compile(r'^[ \t]*"(\./wheels/[^"]+\.whl)",?[ \t]*(#.*)?\n', re.MULTILINE)


def generation_manifests(text: str, generations: list[Generation]) -> dict[Generation, str]:
    """Each generation's blender_manifest.toml, made from the repository's (``text``, comments
    kept): its ``blender_version_min`` and ``blender_version_max`` and, of the ``wheels``, only
    those its Python installs. Stops when the repository's manifest sets a maximum of its own,
    its minimum is not the oldest generation's, or it is not written one setting a line."""
    source = tomllib.loads(text)
    if "blender_version_max" in source:
        raise SystemExit(
            "blender_manifest.toml sets blender_version_max: remove it, the build writes each "
            "zip's range from addon/compat.py BLENDER_PYTHON"
        )
    oldest = generations[0].version_min
    if source.get("blender_version_min") != oldest:
        raise SystemExit(
            f"blender_manifest.toml blender_version_min {source.get('blender_version_min')} "
            f"must be {oldest}, the oldest Blender in addon/compat.py BLENDER_PYTHON"
        )
    out = {}
    for gen in generations:
        wheels = [w for w in source.get("wheels", []) if serves_python(Path(w).name, gen.python)]
        lines = f'blender_version_min = "{gen.version_min}"'
        if gen.version_max is not None:
            lines += f'\nblender_version_max = "{gen.version_max}"'
        new = _VERSION_MIN_LINE.sub(lines, text, count=1)
        new = _WHEEL_LINE.sub(lambda m, keep=frozenset(wheels): m[0] if m[1] in keep else "", new)
        new = (
            "# Made by .ci/build_extension.py from the repository's blender_manifest.toml for "
            f"Blender {gen.label.replace('_', ' ')}\n# (Python {gen.python[0]}.{gen.python[1]}): "
            "its own version range, and only that Python's wheels.\n" + new
        )
        want = {**source, "blender_version_min": gen.version_min, "wheels": wheels}
        if gen.version_max is not None:
            want["blender_version_max"] = gen.version_max
        if tomllib.loads(new) != want:
            raise SystemExit(
                f"blender_manifest.toml: could not write Blender {gen.label}'s manifest from it; "
                'keep `blender_version_min = "..."` on one line, and one `"./wheels/<file>.whl",` '
                "a line in `wheels`"
            )
        out[gen] = new
    return out

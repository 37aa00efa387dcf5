"""Our VDB files as other tools meet them: header bytes, file format versions across the two
environments (Blender 5.0's OpenVDB 12, Blender 5.2's OpenVDB 13), and what --half saves.

The README's table of file format versions is checked against files each environment really
writes (a subprocess of its own interpreter; an environment that is not set up is skipped).
"""

from __future__ import annotations

import json
import re
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from label_volumes import api
from label_volumes.convert.manifest import read_manifest

from helpers import ROOT, SAMPLE_LABELS, dense, read_grids

README = ROOT / "README.md"
#: OpenVDB's magic number, the first 8 bytes of every VDB file (int64 0x56444220, little-endian).
MAGIC = b" BDV\0\0\0\0"
ENVIRONMENTS = (".venv", ".venv313")


def header(path: Path) -> tuple[int, int, int]:
    """(file format version, library major, library minor) from a VDB file's first bytes."""
    data = Path(path).read_bytes()[:20]
    assert data[:8] == MAGIC, f"{path} is not a VDB file"
    return struct.unpack("<III", data[8:20])


def readme_versions() -> dict[str, tuple[int, int, int]]:
    """The README's table: environment -> (file format version, OpenVDB major, minor)."""
    rows = {}
    for line in README.read_text(encoding="utf-8").splitlines():
        m = re.match(r"\| `(\.venv\w*)` [^|]*\| (\d+)\.(\d+) \| (\d+) \|", line)
        if m:
            rows[m[1]] = (int(m[4]), int(m[2]), int(m[3]))
    return rows


def interpreter(env: str) -> Path:
    """The environment's Python; skips the test where that environment is not set up."""
    python = ROOT / env / "bin" / "python"
    if not python.is_file():
        pytest.skip(f"{env} is not set up")
    return python


def run_python(env: str, code: str, *args: str) -> subprocess.CompletedProcess:
    """Run ``code`` in the environment's interpreter (it fails the test if the code fails)."""
    done = subprocess.run([str(interpreter(env)), "-c", textwrap.dedent(code), *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return done


def convert_in(env: str, out: Path) -> Path:
    """Convert two structures of the sample with ``env``'s OpenVDB; returns the folder."""
    code = """
        import sys
        from label_volumes import api
        api.convert(sys.argv[1], sys.argv[2], labels=[2, 5], combined=True)
    """
    run_python(env, code, str(SAMPLE_LABELS), str(out))
    return out


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    """The sample's structures 2 and 5 converted by each environment that is set up."""
    tmp = tmp_path_factory.mktemp("versions")
    folders = {}
    for env in ENVIRONMENTS:
        if (ROOT / env / "bin" / "python").is_file():
            folders[env] = convert_in(env, tmp / env.lstrip("."))
    return folders


@pytest.mark.parametrize("env", ENVIRONMENTS)
def test_the_readme_says_which_file_format_version_each_environment_writes(env, written):
    if env not in written:
        pytest.skip(f"{env} is not set up")
    table = readme_versions()
    assert set(table) == set(ENVIRONMENTS)
    folder = written[env]
    manifest = read_manifest(folder)
    files = [folder / s.file for s in manifest.structures] + [folder / "atlas.vdb"]
    for path in files:
        assert header(path) == table[env], path
    assert manifest.vdb_file_version == table[env][0]
    # which also is what the library says of itself
    code = """
        from label_volumes.convert.vdb import openvdb
        vdb = openvdb()
        print(vdb.FILE_FORMAT_VERSION, *vdb.LIBRARY_VERSION[:2])
    """
    said = run_python(env, code).stdout.split()
    assert tuple(int(v) for v in said) == table[env]


def test_a_file_from_blender_52_reads_in_blender_50_with_a_warning(written):
    """What the README promises OpenVDB 12 readers: the warning, then the same grid."""
    if set(written) != set(ENVIRONMENTS):
        pytest.skip("needs both environments")
    new = written[".venv313"]
    old = written[".venv"]
    files = [s.file for s in read_manifest(new).structures]
    code = """
        import json, sys
        import numpy as np
        import bpy
        from label_volumes.convert.vdb import openvdb
        vdb = openvdb()
        report = {}
        for name in sys.argv[3:]:
            new, old = vdb.read(sys.argv[1] + "/" + name, "density"), vdb.read(
                sys.argv[2] + "/" + name, "density")
            lo, hi = old.evalActiveVoxelBoundingBox()
            shape = [h - l + 1 for l, h in zip(lo, hi)]
            a, b = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
            old.copyToArray(a, ijk=lo)
            new.copyToArray(b, ijk=lo)
            volume = bpy.data.volumes.new(name)
            volume.filepath = sys.argv[1] + "/" + name
            volume.grids.load()
            report[name] = {
                "same_values": bool(np.array_equal(a, b)),
                "same_count": new.activeVoxelCount() == old.activeVoxelCount(),
                "label": int(new["label"]),
                "blender_loaded": bool(volume.grids.is_loaded),
                "blender_error": volume.grids.error_message,
                "blender_grids": [g.name for g in volume.grids],
            }
        print(json.dumps(report))
    """
    done = run_python(".venv", code, str(new), str(old), *files)
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert "unsupported VDB file format (expected version 224 or earlier, got version 225)" in (
        done.stdout + done.stderr
    )
    for name, r in report.items():
        assert r["same_values"] and r["same_count"], name
        assert r["blender_loaded"] and r["blender_error"] == "", name
        assert r["blender_grids"] == ["density"], name


def test_both_environments_write_the_same_bytes_but_the_header_numbers(written):
    """Why OpenVDB 12 reads OpenVDB 13's files right: beyond the file format and library
    versions (bytes 8-20) and the random UUID (bytes 21-57), the files are the same."""
    if set(written) != set(ENVIRONMENTS):
        pytest.skip("needs both environments")
    manifest = read_manifest(written[".venv"])
    for rel in [s.file for s in manifest.structures] + ["atlas.vdb"]:
        old, new = ((written[env] / rel).read_bytes() for env in ENVIRONMENTS)
        assert len(old) == len(new), rel
        assert old[:8] == new[:8] == MAGIC
        assert old[57:] == new[57:], rel
        assert header(written[".venv"] / rel) != header(written[".venv313"] / rel)


def test_plain_blender_imports_one_structure_as_the_readme_says(blender, tmp_path):
    """Add > Volume > Import OpenVDB on one structure's file: both grids, and a Principled
    Volume reads ``density`` without being told."""
    manifest = api.convert(SAMPLE_LABELS, tmp_path / "atlas", labels=[2], level_set=True)
    path = tmp_path / "atlas" / manifest.structures[0].file
    result = blender.ops.object.volume_import(
        filepath=str(path), directory=str(path.parent), files=[{"name": path.name}]
    )
    assert result == {"FINISHED"}
    (obj,) = blender.data.objects
    assert obj.type == "VOLUME"
    obj.data.grids.load()
    assert obj.data.grids.is_loaded, obj.data.grids.error_message
    assert [g.name for g in obj.data.grids] == ["density", "surface"]
    material = blender.data.materials.new("plain")
    node = material.node_tree.nodes.new("ShaderNodeVolumePrincipled")
    assert node.inputs["Density Attribute"].default_value == "density"


def test_half_saves_about_a_quarter(tmp_path):
    """The --half help and the README say "about a quarter": measured on the sample."""
    full = api.convert(SAMPLE_LABELS, tmp_path / "full")
    half = api.convert(SAMPLE_LABELS, tmp_path / "half", half=True)
    size_full = sum((tmp_path / "full" / s.file).stat().st_size for s in full.structures)
    size_half = sum((tmp_path / "half" / s.file).stat().st_size for s in half.structures)
    saved = 1 - size_half / size_full
    assert 0.15 < saved < 0.35, saved
    (a,) = read_grids(tmp_path / "full" / full.structures[0].file)
    (b,) = read_grids(tmp_path / "half" / half.structures[0].file)
    assert np.array_equal(dense(b)[0], dense(a)[0].astype(np.float16).astype(np.float32))


def test_the_current_environment_writes_what_the_readme_says(tmp_path):
    """In-process: the manifest's version is the header's, as the README's table gives it."""
    env = ".venv313" if sys.version_info >= (3, 13) else ".venv"
    manifest = api.convert(SAMPLE_LABELS, tmp_path / "here", labels=[2])
    version = header(tmp_path / "here" / manifest.structures[0].file)
    assert version == readme_versions()[env]
    assert manifest.vdb_file_version == version[0]

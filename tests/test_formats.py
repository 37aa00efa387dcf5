"""The table of formats: what derives from it, and that VTK stays out until a file needs it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from label_volumes.convert import readers
from label_volumes.convert.errors import InputError
from label_volumes.convert.readers import FORMATS, SUFFIXES, file_browser_glob, format_of, stem


def test_suffixes_come_from_the_table() -> None:
    assert tuple(s for f in FORMATS for s in f.suffixes) == SUFFIXES
    assert len(set(SUFFIXES)) == len(SUFFIXES)
    assert all(s == s.lower() and s.startswith(".") for s in SUFFIXES)
    for fmt in FORMATS:
        assert fmt.description and "\n" not in fmt.description
        for suffix in fmt.suffixes:
            assert format_of(f"Brain{suffix.upper()}") is fmt


def test_longest_suffix_wins() -> None:
    assert format_of("brain.seg.nrrd").name == "NRRD"
    assert format_of("brain.nii.gz").name == "NIfTI"
    assert format_of("brain.tif") is None
    assert stem(Path("/x/brain.seg.nrrd")) == "brain"
    assert stem(Path("brain.nii.gz")) == "brain"
    assert stem(Path("Brain.NII.GZ")) == "Brain"
    assert stem(Path("brain.mha")) == "brain"
    assert stem(Path("brain.v2.tif")) == "brain.v2"  # not a label field: like Path.stem
    assert stem(Path(".nii")) == ".nii"


def test_file_browser_glob_covers_every_suffix_once() -> None:
    patterns = file_browser_glob().split(";")
    assert "*.nii.gz" in patterns and "*.nii" in patterns
    assert "*.seg.nrrd" not in patterns  # *.nrrd matches it already
    for suffix in SUFFIXES:
        assert any(suffix.endswith(p[1:]) for p in patterns)
    assert len(patterns) == len(set(patterns))


def test_unknown_type_lists_the_table(tmp_path: Path) -> None:
    path = tmp_path / "labels.tif"
    path.write_bytes(b"II*\0")
    with pytest.raises(InputError) as info:
        readers.read_label_field(path)
    assert str(info.value) == (
        f"{path}: unknown label field type (expected one of {', '.join(SUFFIXES)})"
    )
    assert SUFFIXES == (
        ".mha", ".mhd", ".nrrd", ".seg.nrrd", ".nii", ".nii.gz", ".mgz", ".mgh", ".vti",
    )  # fmt: skip


def test_cli_help_uses_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    from label_volumes.cli import main

    with pytest.raises(SystemExit) as info:
        main(["convert", "--help"])
    assert info.value.code == 0
    help_text = capsys.readouterr().out
    for fmt in FORMATS:
        assert fmt.name in help_text
        assert all(s in help_text for s in fmt.suffixes)


def test_vtk_is_imported_only_when_a_file_needs_it(tmp_path: Path) -> None:
    """Importing the readers (CLI, add-on) or reading NIfTI, MGH and NRRD does not load VTK."""
    nib = pytest.importorskip("nibabel")
    nrrd = pytest.importorskip("nrrd")
    import numpy as np

    data = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    files = [tmp_path / "labels.nii.gz", tmp_path / "labels.mgz", tmp_path / "labels.nrrd"]
    nib.save(nib.Nifti1Image(data, np.eye(4)), files[0])
    nib.save(nib.MGHImage(data, np.eye(4)), files[1])
    nrrd.write(str(files[2]), data)
    code = (
        "import sys\n"
        "from label_volumes.convert.readers import read_label_field\n"
        f"for path in {[str(f) for f in files]!r}:\n"
        "    read_label_field(path)\n"
        "assert not [m for m in sys.modules if m.startswith('vtk')], 'VTK was imported'\n"
        "from label_volumes.convert.readers import vtk_io\n"
        "assert 'vtkmodules' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

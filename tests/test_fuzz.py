"""Damaged inputs (issue 19): a fast sample of benchmarks/fuzz.py's seeded mutations, every
format, each converted in a child process within 10 s (tests/fuzzing.py), and the failures
the full run found, each answered in one line now."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import fuzzing
import numpy as np
import pytest
from fuzzing import SEEDS, Outcome, labels

from label_volumes import api
from label_volumes.convert.errors import InputError

pytest.importorskip("SimpleITK")
pytest.importorskip("nibabel")
pytest.importorskip("nrrd")


def test_a_sample_of_damaged_inputs_is_answered_in_one_line():
    """In a process of its own: this one may have loaded Blender, whose threads make forked
    children hang."""
    done = subprocess.run([sys.executable, str(Path(fuzzing.__file__)), "3", "7"],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    outcomes = [Outcome(**o) for o in json.loads(done.stdout.strip().splitlines()[-1])]
    assert len(outcomes) == 3 * len(SEEDS)
    bad = [f"{o.seed}, {o.mutation}: {o.result} {o.message}" for o in outcomes if not o.ok]
    assert not bad, "\n".join(bad)
    assert max(o.seconds for o in outcomes) < 10.0
    assert {o.result for o in outcomes} <= {"converted", "refused"}


def _mgh(path: Path, spacing: float) -> Path:
    import nibabel as nib

    nib.save(nib.MGHImage(labels().transpose(2, 1, 0).astype(np.int32), np.eye(4)), str(path))
    data = bytearray(path.read_bytes())
    data[30:42] = struct.pack(">fff", spacing, 1.0, 1.0)  # the header's voxel sizes
    path.write_bytes(bytes(data))
    return path


def test_an_absurd_voxel_spacing_is_refused_in_one_line(tmp_path):
    """OpenVDB raised ArithmeticError (a nearly singular transform) with a traceback."""
    src = _mgh(tmp_path / "tiny.mgh", 1e-30)
    with pytest.raises(InputError, match=r"tiny\.mgh: a voxel spacing of 1e-30 .* outside"):
        api.convert(src, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def _cut_chunk(path: Path) -> None:
    chunk = path / "0" / "0.0.0"
    chunk.write_bytes(chunk.read_bytes()[:20])  # blosc: "error during decompression"


def _zarray(**changes):
    def change(path: Path) -> None:
        meta = json.loads((path / "0" / ".zarray").read_text())
        meta.update(changes)
        (path / "0" / ".zarray").write_text(json.dumps(meta))

    return change


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_cut_chunk, r"cannot read the chunk at voxel \(0, 0, 0\)"),  # was a blosc RuntimeError
        # zarr 3 refuses it on opening, zarr 2 lets the reader say it
        (_zarray(chunks=[4, -5, 4]), r"positive whole numbers, one per axis|cannot open the Zarr"),
        (_zarray(shape=[5, 6, 10**20]), r"its array claims .* TB .*a damaged \.zarray"),  # hung
    ],
)
def test_damaged_ome_zarr_arrays_are_refused_in_one_line(tmp_path, damage, message):
    from fuzzing import _write_omezarr

    path = tmp_path / "cells.ome.zarr"
    _write_omezarr(path)
    damage(path)
    with pytest.raises(InputError, match=message):
        api.convert(path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_metaimage_claiming_more_voxels_than_memory_is_refused_before_reading(tmp_path):
    """A zlib MetaImage whose DimSize became 1e12 x ... made VTK abort (SIGABRT)."""
    from fuzzing import _write_mha

    path = tmp_path / "big.mha"
    _write_mha(path, compressed=True)
    data = path.read_bytes()
    start = data.index(b"DimSize = ")
    end = data.index(b"\n", start)
    path.write_bytes(data[:start] + b"DimSize = 7 6 1000000000000" + data[end:])
    with pytest.raises(InputError, match=r"big\.mha: its header claims 42,000,000,000,000 voxels"):
        api.convert(path, tmp_path / "out")


def test_a_brainglobe_ancestor_missing_from_the_table_is_left_out(tmp_path):
    """A structure's id path naming an id the table lacks raised KeyError."""
    from zarr_fixtures import write_brainglobe_classic

    folder = write_brainglobe_classic(tmp_path / "atlas")
    rows = json.loads((folder / "structures.json").read_text())
    for row in rows:
        row["structure_id_path"] = [123456789 if v == 315 else v for v in row["structure_id_path"]]
    (folder / "structures.json").write_text(json.dumps(rows))
    manifest = api.convert(folder, tmp_path / "out")
    assert {s.label for s in manifest.structures} >= {385, 985, 1009}

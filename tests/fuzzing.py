"""Damaged inputs for every reader (issue 19): valid seeds, seeded mutations, and a runner that
converts each mutated input in a child process of its own, with a time limit.

Used by ``benchmarks/fuzz.py`` (a few hundred cases per format) and by ``tests/test_fuzz.py``
(a fast sample). A case passes when the conversion ends within :data:`TIME_LIMIT_S` either
correctly or with one line (``InputError``/``ArgumentError``, nothing written), never with a
traceback, a crash or a hang; the child's peak memory is recorded.
"""

from __future__ import annotations

import gzip
import os
import re
import resource
import shutil
import signal
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TIME_LIMIT_S = 10.0
#: Address space a case may take (bytes): a header claiming terabytes must be refused before
#: it allocates; a few GB is what a correct conversion of these small files never needs.
MEMORY_LIMIT = 4 * 2**30
VOLUME = (7, 6, 5)


def labels() -> np.ndarray:
    """A small label volume (x fastest on disk for the writers below): 0..3."""
    a = np.zeros(VOLUME[::-1], np.uint8)  # z, y, x
    a[1:4, 1:4, 1:5] = 1
    a[2:5, 2:5, 3:7] = 2
    a[0, 0, 0] = 3
    return a


# --- seeds -------------------------------------------------------------------------------------


def _write_mha(path: Path, compressed: bool) -> None:
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(labels())
    img.SetSpacing((0.5, 0.6, 0.7))
    img.SetOrigin((1.0, 2.0, 3.0))
    sitk.WriteImage(img, str(path), useCompression=compressed)


def _write_nrrd(path: Path, encoding: str) -> None:
    import nrrd

    header = {
        "space": "left-posterior-superior",
        "encoding": encoding,
        "space directions": np.diag([0.5, 0.6, 0.7]),
        "space origin": [1.0, 2.0, 3.0],
    }
    nrrd.write(str(path), np.ascontiguousarray(labels().transpose(2, 1, 0)), header)


def _write_nifti(path: Path) -> None:
    import nibabel as nib

    affine = np.diag([0.5, 0.6, 0.7, 1.0])
    nib.save(nib.Nifti1Image(labels().transpose(2, 1, 0).copy(), affine), str(path))


def _write_mgh(path: Path) -> None:
    import nibabel as nib

    affine = np.diag([0.5, 0.6, 0.7, 1.0])
    nib.save(nib.MGHImage(labels().transpose(2, 1, 0).astype(np.int32), affine), str(path))


def _write_vti(path: Path) -> None:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    img = vtkImageData()
    img.SetDimensions(*VOLUME)
    img.SetSpacing(0.5, 0.6, 0.7)
    arr = numpy_to_vtk(labels().ravel(), deep=True)
    arr.SetName("labels")
    img.GetPointData().SetScalars(arr)
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(img)
    writer.SetDataModeToAppended()
    writer.EncodeAppendedDataOff()
    writer.Write()


def _write_brainglobe(path: Path) -> None:
    from zarr_fixtures import write_brainglobe_classic

    write_brainglobe_classic(path)


def _write_omezarr(path: Path) -> None:
    from zarr_fixtures import multiscales, write_ome_zarr2

    axes = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
    ms = multiscales(axes, [[1.0, 1.0, 1.0]], [[0.0, 0.0, 0.0]])
    write_ome_zarr2(path, [labels().astype(np.uint32)], ms)


def _write_colors(path: Path) -> None:
    path.write_text("0,background,0,0,0,0\n1,one,255,0,0,255\n2,two,0,255,0,255\n"
                    "3,three,0,0,255,255\n")  # fmt: skip


def _write_toml(path: Path) -> None:
    path.write_text('source = "labels.mha"\nsize = [64, 64]\npreset = "draft"\n\n'
                    '[[render]]\noutput = "a.png"\nopacity = 0.3\nclip_plane = [0, 0, 1, 0, 0, 1]\n'
                    '\n[[render]]\noutput = "b.png"\nshading = "lit"\ncamera_view_angle = 30\n'
                    'structure = { "one" = "hidden", "2" = "0.05" }\n')  # fmt: skip


@dataclass(frozen=True)
class Seed:
    """A format's valid input: how to write it and which of its files the mutations touch."""

    name: str
    file: str  # the input's name (a file or a folder)
    write: Callable[[Path], None]
    #: The files a mutation picks from (relative to the input; "" is the input itself).
    targets: tuple[str, ...] = ("",)
    #: How the case is run: "convert" the input, convert the seed's mha "with_colors" it, or
    #: "plan" a render batch from it (the TOML file).
    run: str = "convert"


SEEDS: tuple[Seed, ...] = (
    Seed("MetaImage raw", "labels.mha", lambda p: _write_mha(p, False)),
    Seed("MetaImage zlib", "labels.mha", lambda p: _write_mha(p, True)),
    Seed("NRRD raw", "labels.nrrd", lambda p: _write_nrrd(p, "raw")),
    Seed("NRRD gzip", "labels.nrrd", lambda p: _write_nrrd(p, "gzip")),
    Seed("NIfTI", "labels.nii", _write_nifti),
    Seed("NIfTI gzip", "labels.nii.gz", _write_nifti),
    Seed("MGH", "labels.mgh", _write_mgh),
    Seed("MGZ", "labels.mgz", _write_mgh),
    Seed("VTI", "labels.vti", _write_vti),
    Seed("BrainGlobe folder", "atlas", _write_brainglobe,
         ("metadata.json", "structures.json", "annotation.tiff")),
    Seed("OME-Zarr group", "cells.ome.zarr", _write_omezarr, (".zattrs", "0/.zarray", "0/0.0.0")),
    Seed("colour table", "colors.txt", _write_colors, run="with_colors"),
    Seed("TOML batch", "batch.toml", _write_toml, run="plan"),
)  # fmt: skip


# --- mutations ---------------------------------------------------------------------------------

_NUMBER = re.compile(rb"-?\d+(\.\d+)?(e[-+]?\d+)?")
ABSURD = (b"0", b"-5", b"1e12", b"1000000", b"4294967296", b"nan", b"inf", b"-inf", b"1e-300",
          b"99999999999999999999")  # fmt: skip


def _unzip(data: bytes) -> tuple[bytes, bool]:
    if data[:2] == b"\x1f\x8b":
        try:
            return gzip.decompress(data), True
        except (OSError, EOFError):
            pass
    return data, False


def mutate(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One seeded mutation of a file's bytes and what it did."""
    inner, zipped = _unzip(data)
    kind = rng.choice(["truncate", "flip_header", "flip_any", "number", "binary_field",
                       "cut_payload"])  # fmt: skip
    if kind == "truncate":
        n = int(rng.integers(0, max(1, len(data))))
        return data[:n], f"truncated to {n} of {len(data)} bytes"
    if kind == "cut_payload" and zipped:
        n = int(rng.integers(10, max(11, len(data) - 1)))
        return data[:n], f"compressed payload cut at {n} of {len(data)} bytes"
    body = bytearray(inner)
    if kind in ("flip_header", "flip_any", "cut_payload") and body:
        span = min(len(body), 512) if kind == "flip_header" else len(body)
        for _ in range(int(rng.integers(1, 9))):
            body[int(rng.integers(0, span))] ^= 1 << int(rng.integers(0, 8))
        what = f"bits flipped in the first {span} bytes"
    elif kind == "number" and _NUMBER.search(bytes(body[:4096])):
        found = list(_NUMBER.finditer(bytes(body[:4096])))
        m = found[int(rng.integers(0, len(found)))]
        new = ABSURD[int(rng.integers(0, len(ABSURD)))]
        body[m.start() : m.end()] = new
        what = f"number {m.group().decode(errors='replace')!r} at {m.start()} -> {new.decode()}"
    else:  # a binary header field: a 16/32-bit integer or float at an offset in the header
        off = int(rng.integers(0, max(1, min(len(body), 348) - 4)))
        fmt = rng.choice(["<h", ">i", "<i", "<f", ">f"])
        value = rng.choice([0, -1, 32767, 2**31 - 1, float("nan"), float("inf"), 1e30])
        try:
            packed = struct.pack(str(fmt), int(value) if "f" not in fmt else float(value))
        except (struct.error, ValueError, OverflowError):
            packed = b"\xff\xff\xff\xff"
        body[off : off + len(packed)] = packed
        what = f"{fmt} {value} written at byte {off}"
    out = bytes(body)
    return (gzip.compress(out) if zipped else out), what


# --- running a case -----------------------------------------------------------------------------


@dataclass
class Outcome:
    """How one case ended."""

    seed: str
    mutation: str
    result: str  # "converted", "refused", "traceback", "crash", "hang", "left output"
    seconds: float
    peak_mb: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.result in ("converted", "refused")


def make_case(seed: Seed, work: Path, rng: np.random.Generator) -> tuple[Path, str]:
    """The seed written into ``work`` with one of its files mutated: (input, what was done)."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    base = work / seed.file
    if seed.run in ("with_colors", "plan"):  # the label field the table or batch names
        _write_mha(work / "labels.mha", False)
    seed.write(base)
    target = seed.targets[int(rng.integers(0, len(seed.targets)))]
    path = base / target if target else base
    data, what = mutate(path.read_bytes(), rng)
    path.write_bytes(data)
    return base, f"{target or seed.file}: {what}"


def _child(seed: Seed, source: Path, out: Path, fd: int) -> None:
    """In the child: run the case, report one line on ``fd``, exit 0 (a traceback: 3)."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    from label_volumes import api
    from label_volumes.convert.errors import LabelVolumesError

    try:
        if seed.run == "plan":
            from label_volumes.addon.render.cli import jobs_from_args
            from label_volumes.cli import build_parser

            os.chdir(source.parent)
            jobs_from_args(build_parser().parse_args(["render", "--scene", str(source)]))
        elif seed.run == "with_colors":
            api.convert(source.parent / "labels.mha", out, colors=source)
        else:
            api.convert(source, out)
        line = "converted"
    except LabelVolumesError as exc:
        text = str(exc)
        lines = text.strip().splitlines()
        listed = re.fullmatch(r"\d+ problems:", lines[0]) and all(
            x.startswith("  ") for x in lines[1:]
        )
        line = "refused " + (text if len(lines) == 1 or listed else "MULTILINE " + text)
    except SystemExit as exc:  # argparse
        line = f"refused exit {exc.code}"
    except BaseException as exc:
        import traceback

        ours = ("label_volumes", "/convert/", "/addon/")
        frames = [f for f in traceback.extract_tb(exc.__traceback__)
                  if any(part in f.filename for part in ours)]  # fmt: skip
        where = f" at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""
        line = f"traceback {type(exc).__name__}: {exc}{where}"
        os.write(fd, line.replace("\n", " | ").encode()[:4000])
        os._exit(3)
    os.write(fd, line.replace("\n", " | ").encode()[:4000])
    os._exit(0)


def run_case(seed: Seed, source: Path, mutation: str) -> Outcome:
    """Run one case in a forked child with :data:`TIME_LIMIT_S` and :data:`MEMORY_LIMIT`."""
    out = source.parent / "out"
    read, write = os.pipe()
    start = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(read)
        try:
            _child(seed, source, out, write)
        finally:
            os._exit(4)
    os.close(write)
    deadline = start + TIME_LIMIT_S
    status = rusage = None
    while time.perf_counter() < deadline:
        done, status, rusage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.01)
    else:
        os.kill(pid, signal.SIGKILL)
        _, status, rusage = os.wait4(pid, 0)
        os.close(read)
        return Outcome(seed.name, mutation, "hang", time.perf_counter() - start,
                       rusage.ru_maxrss / 1024)  # fmt: skip
    seconds = time.perf_counter() - start
    text = os.read(read, 8192).decode(errors="replace")
    os.close(read)
    peak = rusage.ru_maxrss / 1024 if rusage is not None else 0.0
    code = os.waitstatus_to_exitcode(status) if status is not None else -1
    if code < 0 or not text:
        return Outcome(seed.name, mutation, "crash", seconds, peak, f"exit {code}")
    kind, _, message = text.partition(" ")
    if kind == "refused" and message.startswith("MULTILINE"):
        kind = "traceback"  # several lines where one was due
    if kind == "refused" and out.exists() and any(out.iterdir()):
        kind = "left output"
    return Outcome(seed.name, mutation, kind, seconds, peak, message[:300])


def fuzz(seeds: tuple[Seed, ...], cases: int, work: Path, seed: int = 0,
         on_case: Callable[[Outcome], None] | None = None) -> list[Outcome]:  # fmt: skip
    """``cases`` mutations of each seed, each run by :func:`run_case`."""
    import label_volumes.addon.render.cli
    import label_volumes.api
    import label_volumes.cli
    import label_volumes.convert.pipeline
    import label_volumes.convert.readers  # noqa: F401

    rng = np.random.default_rng(seed)
    outcomes = []
    for s in seeds:
        for n in range(cases):
            source, what = make_case(s, work / f"case_{n % 4}", rng)
            outcome = run_case(s, source, what)
            outcomes.append(outcome)
            if on_case is not None:
                on_case(outcome)
    return outcomes


def main() -> None:
    """``python tests/fuzzing.py CASES SEED``: run :func:`fuzz` on every seed in a process of
    its own (forking from one that loaded Blender hangs the children) and print the outcomes
    as JSON."""
    import json
    import tempfile

    cases, seed = int(sys.argv[1]), int(sys.argv[2])
    with tempfile.TemporaryDirectory(prefix="lv-fuzz-") as tmp:
        outcomes = fuzz(SEEDS, cases, Path(tmp), seed)
    print(json.dumps([o.__dict__ for o in outcomes]))


if __name__ == "__main__":  # pragma: no cover
    main()

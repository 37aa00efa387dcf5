"""A TOML batch is checked whole before the first render (issue 19): every problem of every
job listed at once, each naming the file and the job, with "did you mean"."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_render_cli import parse

from label_volumes.addon.render.cli import jobs_from_args
from label_volumes.convert.errors import ArgumentError

from helpers import SAMPLE


def test_every_problem_of_a_batch_is_listed_at_once(tmp_path: Path) -> None:
    """Issue 19: a misspelled key in job 1, a bad choice in job 2 and a bad value in job 3 are
    one error of three lines, each naming the file and its job, with "did you mean"."""
    scene = tmp_path / "batch.toml"
    scene.write_text(
        f'source = "{SAMPLE}"\nsize = [64, 64]\n\n'
        '[[render]]\noutput = "a.png"\nopactiy = 0.3\n\n'
        '[[render]]\noutput = "b.png"\nshading = "lit-trace"\n\n'
        '[[render]]\noutput = "c.png"\nturntable = 2.5\n'
    )
    with pytest.raises(ArgumentError) as caught:
        jobs_from_args(parse("--scene", str(scene)))
    lines = str(caught.value).splitlines()
    assert lines[0] == "3 problems:"
    assert lines[1] == f"  {scene} [[render]] 1: unknown key 'opactiy' (did you mean 'opacity'?)"
    assert lines[2] == (
        f"  {scene} [[render]] 2: shading must be one of emission, lit, lit-traced, got "
        "'lit-trace' (did you mean 'lit-traced'?)"
    )
    assert lines[3] == f"  {scene} [[render]] 3: turntable must be a whole number, got 2.5"


def test_a_batch_of_missing_sources_is_bad_input_listed_at_once(tmp_path: Path) -> None:
    from label_volumes.convert.errors import InputError

    scene = tmp_path / "batch.toml"
    scene.write_text(
        '[[render]]\nsource = "gone1.mha"\noutput = "a.png"\n\n'
        '[[render]]\nsource = "gone2.mha"\noutput = "b.png"\n'
    )
    with pytest.raises(InputError) as caught:  # exit code 1: bad input, not bad arguments
        jobs_from_args(parse("--scene", str(scene)))
    text = str(caught.value)
    assert text.splitlines() == [
        "2 problems:",
        f"  {scene} [[render]] 1: source not found: {tmp_path / 'gone1.mha'}",
        f"  {scene} [[render]] 2: source not found: {tmp_path / 'gone2.mha'}",
    ]

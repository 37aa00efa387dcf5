"""The package metadata reads without setuptools' deprecation warnings (as ``make demo`` shows)."""

from __future__ import annotations

import tomllib
import warnings

import pytest

from helpers import ROOT


def test_license_is_an_spdx_expression_without_deprecation_warnings(monkeypatch):
    setuptools = pytest.importorskip("setuptools")
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    monkeypatch.chdir(ROOT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dist = apply_configuration(Distribution(), ROOT / "pyproject.toml")
    assert [str(w.message) for w in caught] == []  # e.g. "`project.license` as a TOML table"
    assert dist.metadata.license_expression == "GPL-3.0-or-later"
    assert dist.metadata.license_files == ["LICENSE"]
    build = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]
    assert build["requires"] == ["setuptools>=77"]  # the first to take SPDX license strings
    assert int(setuptools.__version__.split(".")[0]) >= 77

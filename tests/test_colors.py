"""Colour arithmetic: sRGB <-> linear, 8-bit RGB to unit floats, and distinct_colors (the
generated colours of labels without one)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from label_volumes.convert.colors import (
    distinct_colors,
    linear_to_srgb,
    rgb255_to_unit,
    srgb_to_linear,
)


def test_srgb_known_values():
    assert srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-5)
    assert srgb_to_linear(0.0) == 0.0
    assert srgb_to_linear(1.0) == pytest.approx(1.0)
    assert srgb_to_linear(0.04045) == pytest.approx(0.04045 / 12.92)
    assert linear_to_srgb(0.21404114) == pytest.approx(0.5, abs=1e-6)
    assert linear_to_srgb(0.0031308) == pytest.approx(0.0031308 * 12.92)
    # a float gives a Python float (not numpy's float64, which isinstance(.., float) also takes)
    assert type(srgb_to_linear(0.5)) is float
    assert type(srgb_to_linear(np.float64(0.5))) is float
    assert type(linear_to_srgb(np.float32(0.5))) is float


def test_srgb_round_trip_arrays():
    values = np.linspace(0.0, 1.0, 1001)
    linear = srgb_to_linear(values)
    assert isinstance(linear, np.ndarray) and linear.shape == values.shape
    assert np.all(np.diff(linear) > 0)
    np.testing.assert_allclose(linear_to_srgb(linear), values, atol=1e-12)
    grid = values.reshape(7, 11, 13)
    assert srgb_to_linear(grid).shape == (7, 11, 13)
    pair = srgb_to_linear((0.5, 1.0))
    assert type(pair) is tuple and [type(v) for v in pair] == [float, float]
    assert pair == pytest.approx((0.21404114, 1.0))


def test_rgb255_to_unit():
    assert rgb255_to_unit(255, 0, 51) == (1.0, 0.0, 0.2)
    assert [type(v) for v in rgb255_to_unit(1, 2, 3)] == [float, float, float]
    assert rgb255_to_unit(1, 2, 3) == pytest.approx((1 / 255, 2 / 255, 3 / 255), rel=1e-12)


def min_pairwise(colors) -> float:
    return min(math.dist(a, b) for a, b in itertools.combinations(colors, 2))


@pytest.mark.parametrize("n", [2, 5, 12, 30])
def test_distinct_colors_distinct(n):
    colors = distinct_colors(n)
    assert len(colors) == n
    assert len(set(colors)) == n
    assert min_pairwise(colors) > {2: 0.4, 5: 0.3, 12: 0.15, 30: 0.1}[n]
    for color in colors:
        assert len(color) == 3
        assert all(0.0 <= c <= 1.0 for c in color)
        assert min(color) < 0.9  # not near white
        assert max(color) > 0.2  # not near black


def test_distinct_colors_deterministic_and_prefix_stable():
    assert distinct_colors(20) == distinct_colors(20)
    assert distinct_colors(8) == distinct_colors(20)[:8]
    assert distinct_colors(0) == []


def test_distinct_colors_avoid():
    avoid = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0)]
    colors = distinct_colors(10, avoid=avoid)
    assert len(colors) == 10
    for color in colors:
        assert min(math.dist(color, a) for a in avoid) > 0.15
    assert colors != distinct_colors(10)


def test_distinct_colors_many():
    colors = distinct_colors(600)
    assert len(set(colors)) == 600


def test_distinct_colors_for_a_cell_segmentation():
    """10,000 colours (a label per cell): all different, valid, and prefix-stable past 512."""
    colors = distinct_colors(10_000)
    assert len(set(colors)) == 10_000
    assert all(0.0 <= c <= 1.0 for color in colors for c in color)
    assert distinct_colors(512) == colors[:512]
    assert distinct_colors(700) == colors[:700]
    # the sequence part keeps away from black and white like the sampled part
    assert min(max(c) for c in colors[512:]) > 0.2 and max(min(c) for c in colors[512:]) < 0.9

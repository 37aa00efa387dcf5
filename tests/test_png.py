"""PNG round trips through addon.png (what render crops and the pixel tests rely on)."""

from __future__ import annotations

import numpy as np
import pytest

from label_volumes.addon.render.png import read_png, to_levels, write_png


@pytest.mark.parametrize(("channels", "dtype"), [(3, np.uint8), (4, np.uint8), (3, np.uint16)])
def test_round_trip_keeps_every_value_and_the_top_row(tmp_path, channels, dtype):
    rng = np.random.default_rng(3)
    image = rng.integers(0, np.iinfo(dtype).max, size=(5, 7, channels), dtype=dtype)
    image[0, 0] = 0  # a marker in the top-left corner
    path = tmp_path / "x.png"
    write_png(path, image)
    back = read_png(path)
    assert back.dtype == dtype and np.array_equal(back, image)
    assert to_levels(back)[0, 0].tolist() == [0.0, 0.0, 0.0]
    assert to_levels(back).max() <= 255.0


def test_not_a_png(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(OSError, match="not a readable PNG"):
        read_png(bad)
    with pytest.raises(OSError, match=r"^not a readable PNG file: .*missing\.png$"):
        read_png(tmp_path / "missing.png")

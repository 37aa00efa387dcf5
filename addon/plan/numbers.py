"""The checks every plain-data value shares: a finite number, a whole number, a vector of them."""

from __future__ import annotations

import math
from typing import Any

from ...convert.errors import ArgumentError

__all__ = ["is_number", "is_whole", "vector"]


def is_number(v: Any) -> bool:
    """Whether ``v`` is a finite int or float (not a bool)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def is_whole(v: Any) -> bool:
    """Whether ``v`` is an int (not a bool)."""
    return isinstance(v, int) and not isinstance(v, bool)


def vector(v: Any, n: int, what: str) -> tuple[float, ...]:
    """``v`` as ``n`` floats; ArgumentError ``{what} needs {n} finite numbers, got ...``."""
    if not isinstance(v, list | tuple) or len(v) != n or not all(is_number(x) for x in v):
        raise ArgumentError(f"{what} needs {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)

"""Inclusive integer ranges as command lines write them: ``A`` or ``A-B`` (``--labels``,
``--frames``). Each caller words its own errors; nothing here raises."""

from __future__ import annotations

import re

_RANGE = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


def parse_range(text: str) -> tuple[int, int] | None:
    """``A-B`` as the inclusive range ``(A, B)``, ``A`` alone as ``(A, A)``; spaces may stand
    around each number. None for any other text. A range that runs backwards (B < A) is
    returned as written: the caller refuses it in its own words."""
    match = _RANGE.fullmatch(text)
    if match is None:
        return None
    first = int(match[1])
    return first, int(match[2]) if match[2] is not None else first

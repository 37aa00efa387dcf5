"""A frame's overlays, from its job: which the job asks for (:class:`Overlays`), laid out as
shapes for the frame's camera and image, burnt into the image file written, and the SVG.

The same function lays out a still and every frame of a movie or shard (a frame's overlays
depend only on its job and camera), so they look the same everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...convert.errors import RenderError
from ...convert.manifest import Manifest
from ...convert.output import atomic_file
from ...convert.tables.hierarchy import structures_selected
from ..plan.jobs import RenderJob, split_selectors
from ..plan.userdata.job import legend_entries as user_data_legend
from ..plan.vtk_camera import VtkCamera, project_vtk
from .annotate import annotation_shapes
from .axes import axes_shapes
from .legend import (
    BESIDE,
    Entry,
    beside_width,
    legend_entries,
    legend_shapes,
    shown_structures,
)
from .scale_bar import scale_bar_shapes
from .shapes import RGB8, Measure, Shape, contrast_color, hex_color

__all__ = ["Overlays", "annotated", "frame_overlays", "wants_overlays"]


def wants_overlays(job: RenderJob) -> bool:
    """Whether the job draws any overlay."""
    return (job.scale_bar is not None or job.legend is not None or job.axes
            or job.annotate is not None)  # fmt: skip


@dataclass
class Overlays:
    """The shapes of one frame's overlays, and where they go."""

    shapes: list[Shape]
    svg: bool
    #: Pixels added right of the picture (a legend beside it), in the background's colour.
    widen: int = 0
    fill: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    #: The picture as rendered, before the overlays were burnt in (for the SVG).
    _png: bytes = field(default=b"", repr=False)

    def burn(self, image: Path) -> None:
        """Draw the shapes into the PNG ``image`` (a hidden temporary, before it is put in
        place); with ``svg``, keep the picture as it was for :meth:`write_svg`."""
        from .raster import burn

        self._png = image.read_bytes() if self.svg else b""
        burn(image, self.shapes, self.widen, self.fill)

    def write_svg(self, image: Path, size: tuple[int, int]) -> Path | None:
        """Write ``image``'s SVG (``NAME.svg`` beside it) from the picture kept by
        :meth:`burn`: to a hidden temporary first, then renamed; None without ``svg``."""
        from .svg import svg_document

        if not self.svg:
            return None
        target = image.with_suffix(".svg")
        document = svg_document(self._png, size, self.shapes, self.widen, self.fill)
        try:
            with atomic_file(target, force=True) as tmp:  # the umask's mode, as the image's
                tmp.write_text(document, encoding="utf-8")
        except OSError as exc:
            raise RenderError(f"cannot write {target}: {exc.strerror or exc}") from exc
        return target


def annotated(manifest: Manifest, selectors: str) -> list[int]:
    """The labels ``--annotate`` picks (comma-separated selectors), in manifest order."""
    chosen: set[int] = set()
    for part in split_selectors(selectors):
        chosen.update(structures_selected(manifest, part))
    return [s.label for s in manifest.structures if s.label in chosen]


def overlay_color(job: RenderJob) -> RGB8:
    """The overlays' colour: the job's ``overlay_color``, else black or white, whichever
    stands out on the background (black on a transparent film)."""
    if job.overlay_color is not None:
        return hex_color(job.overlay_color)
    return contrast_color(None if job.transparent else job.background)


def frame_overlays(
    job: RenderJob,
    manifest: Manifest,
    cam: VtkCamera,
    shown: dict[int, RGB8] | None = None,
    centres: dict[int, Any] | None = None,
    measure: Measure | None = None,
) -> Overlays | None:
    """The overlays of a frame of ``job`` seen through ``cam`` (None where it has none).
    The legend lists the ``shown`` structures (label: colour; default: as the job's
    ``--structure`` specs leave them, :func:`.legend.shown_structures`); ``--annotate``
    labels the structures of ``centres`` (label: the centre of its visible part, mm)."""
    if not wants_overlays(job):
        return None
    if measure is None:
        from .raster import measure_text as measure
    size, color = job.size, overlay_color(job)
    shapes: list[Shape] = []
    widen = 0
    if job.scale_bar is not None:
        length = None if job.scale_bar == "auto" else float(job.scale_bar)
        shapes += scale_bar_shapes(cam, size, length, job.scale_bar_corner, color, measure)
    if job.axes:
        shapes += axes_shapes(cam, manifest.space, size, job.axes_corner, color, measure)
    if job.legend is not None:
        if shown is None:
            shown = shown_structures(manifest, job.structures)
        entries = legend_entries(manifest, shown, job.legend)
        entries += [Entry(e.name, tuple(e.color)) for e in user_data_legend(job)]  # points
        shapes += legend_shapes(entries, size, job.legend_corner, color, measure)
        if job.legend_corner == BESIDE:
            widen = beside_width(entries, size, measure)
    if job.annotate is not None and centres:
        names = {st.label: st.name for st in manifest.structures}
        picked = list(centres)  # the structures --annotate picks that show (the caller's)
        points = project_vtk([centres[v] for v in picked], cam, *size) if picked else []
        anchors = [(names[v], float(x), float(y)) for v, (x, y) in zip(picked, points,
                   strict=True) if np.isfinite(x) and np.isfinite(y)]  # fmt: skip
        shapes += annotation_shapes(anchors, size, color, measure)
    fill = (0.0, 0.0, 0.0, 0.0) if job.transparent else (*job.background, 1.0)
    return Overlays(shapes, job.svg, widen, fill)

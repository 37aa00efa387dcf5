"""Tell a label field from an intensity image (MRI, CT) before the heavy work starts.

A label field is piecewise constant: inside a structure, a voxel's neighbour along a row has
the same value, so most labelled voxels repeat their neighbour's value (atlases and cell
segmentations measure 60-95 %; the seed atlas 91 %). An intensity image varies from voxel to
voxel: an int16 T1 template measures about 1 %, a uint8 one about 5 %, and it holds hundreds or
thousands of distinct values, each scattered over most of the volume. Converting one would write
thousands of volume-sized "structures" (262 s and 713 MB for a 6,187-value T1).

The rule: a field is refused as an intensity image when it holds more than
:data:`MAX_VALUES_UNCHECKED` distinct non-zero values *and* fewer than :data:`MIN_REPEAT_FRACTION`
of the neighbour pairs along i that touch a labelled voxel hold the same value twice. The
statistics come from evenly spaced k-slices (at most about :data:`SAMPLE_VOXELS` voxels), so the
check takes well under a second on a 512^3 volume.

The refusal (:class:`IntensityImageError`) names the ways out where it is shown: the command
line's flags (:data:`COMMAND_LINE`, its ``str()``) or the import operator's own options
(:data:`IMPORT_OPERATOR`); the rule and the rest of the message are written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .labelfield import present_labels

#: Fields with at most this many distinct non-zero values are always accepted (cheap anyway).
MAX_VALUES_UNCHECKED = 64
#: Below this share of repeated neighbours (with many values) a field is an intensity image.
MIN_REPEAT_FRACTION = 0.3
#: Voxels sampled (whole k-slices) for the statistics.
SAMPLE_VOXELS = 16_000_000

#: The command-line flag that skips the check.
INSIST_FLAG = "--treat-as-labels"
#: The import operator's options (their names in the panel) that choose labels or skip the check.
LABELS_OPTION = "Labels"
INSIST_OPTION = "Treat As Labels"


@dataclass(frozen=True)
class WaysOut:
    """How the place that shows the refusal lets one choose the labels or insist."""

    choose: str
    insist: str
    after: str = ""


#: ``label-volumes convert`` and ``mesh``.
COMMAND_LINE = WaysOut(
    choose="with --labels",
    insist=f"with {INSIST_FLAG}",
    after=" (label-volumes convert or mesh; then render the converted folder)",
)
#: The panel's *Import Label Field* (its file browser shows both options).
IMPORT_OPERATOR = WaysOut(
    choose=f"in the {LABELS_OPTION} field (like 1,4,10-20)", insist=f"by ticking {INSIST_OPTION}"
)


@dataclass(frozen=True)
class LabelStatistics:
    """What the check measured on the sampled slices."""

    distinct_values: int
    repeat_fraction: float
    sampled_voxels: int

    @property
    def looks_like_intensity(self) -> bool:
        """True where the rule above calls the field an intensity image."""
        return (
            self.distinct_values > MAX_VALUES_UNCHECKED
            and self.repeat_fraction < MIN_REPEAT_FRACTION
        )


def label_statistics(labels: np.ndarray, sample_voxels: int = SAMPLE_VOXELS) -> LabelStatistics:
    """Distinct non-zero values and the share of repeated neighbours along i, on k-slices."""
    nx, ny, nz = labels.shape
    step = max(1, int(np.ceil(nx * ny * nz / max(1, sample_voxels))))
    sample = labels[:, :, ::step]
    same = sample[1:] == sample[:-1]
    labelled = sample != 0
    touching = labelled[1:] | labelled[:-1]
    pairs = int(np.count_nonzero(touching))
    repeated = int(np.count_nonzero(same & touching))
    distinct = int(present_labels(sample[labelled]).size)
    return LabelStatistics(distinct, repeated / pairs if pairs else 1.0, int(sample.size))


class IntensityImageError(InputError):
    """A label field refused as an intensity image; ``str()`` words it for the command line,
    :meth:`worded` for anywhere else."""

    def __init__(self, path: Path | str, stats: LabelStatistics) -> None:
        self.path, self.stats = path, stats
        super().__init__(self.worded(COMMAND_LINE))

    def __reduce__(self) -> tuple:  # worker processes send it back pickled
        return (type(self), (self.path, self.stats))

    def worded(self, ways: WaysOut) -> str:
        """One line naming the file, the reason and the ways out ``ways`` offers."""
        stats = self.stats
        return (
            f"{self.path}: this looks like an intensity image (MRI/CT), not a label field: "
            f"{stats.distinct_values} distinct values, and only {100 * stats.repeat_fraction:.1f} "
            f"% of labelled voxels repeat their neighbour's value (label fields: over "
            f"{100 * MIN_REPEAT_FRACTION:.0f} %). Choose the values {ways.choose}, or insist "
            f"{ways.insist}{ways.after}"
        )


def check_label_field(labels: np.ndarray, path: Path | str) -> LabelStatistics:
    """Refuse an intensity image with one line naming the file, the reason and the way out.

    Raises:
        IntensityImageError: where :attr:`LabelStatistics.looks_like_intensity` holds.
    """
    stats = label_statistics(labels)
    if stats.looks_like_intensity:
        raise IntensityImageError(path, stats)
    return stats

"""Label fields over time (tracked cells, developing atlases): a 4D NIfTI, an OME-Zarr label
image with a t axis, or a numbered series of 3D files, converted one time point at a time into
one atlas folder.

The folder is a 3D conversion's (manifest.py) with each structure's grids once per time point,
``structures/<label>_<safe_name>_<tttt>.vdb`` for t = 0000 .. T-1, an empty grid of the same
name and transform where it has no voxels, so that Blender loads them as one volume sequence
(``is_sequence``); atlas.json adds the times (``time_points``, ``time_unit``) and, for each
structure, ``time_points`` (where it has voxels) and ``file_bytes_series``.

- :mod:`.sources`: what a series is and where it comes from (:func:`open_series`);
- :mod:`.timepoint`: one time point's grid files;
- :mod:`.tracks`: each structure followed through the time points, its atlas.json entry;
- :mod:`.convert`: the conversion (:func:`convert_series`), which pipeline.py hands a series.
"""

from .convert import convert_series
from .sources import Source, TimeSeries, one_path, open_series

__all__ = ["Source", "TimeSeries", "convert_series", "one_path", "open_series"]

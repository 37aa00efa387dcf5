"""Rendering: Cycles settings, the frame loop, batches in processes or on Dask, movies, image
files and the ``render`` command line. Imports properties/ and below."""

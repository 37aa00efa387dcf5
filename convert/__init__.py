"""The Blender-free core: label fields and colour tables in, OpenVDB grids and a manifest out.

``__version__`` is the version of Label Volumes (the package re-exports it), kept here at the
bottom of the layers so that every layer may record it.
"""

__version__ = "0.1.0"

"""The image files a render writes, after Cycles: PNG read and written exactly (:mod:`.png`),
metadata that changes from run to run taken out (:mod:`.metadata`), and the figure overlays
burnt into the picture: a scale bar, a legend and an orientation triad (:mod:`.overlays`),
laid out as plain shapes (:mod:`.shapes`) from the job, the atlas's manifest and the frame's
VTK camera, drawn by :mod:`.raster` (text through Blender's ``blf``) and, with ``--svg``,
written as an SVG beside the image with the render embedded (:mod:`.svg`). No scene access.
"""

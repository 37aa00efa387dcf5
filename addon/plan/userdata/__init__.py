"""Your data in the atlas, as plain data (no bpy): point files (cells) and SWC neurons read and
checked, their colours, and the legend entries that name them (:func:`.job.legend_entries`).
The Blender objects that draw them are :mod:`...scene.userdata`."""

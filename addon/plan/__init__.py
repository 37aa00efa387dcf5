"""What to render, as plain data: jobs and their checks, animation keys, frames, presets,
standard views, VTK camera arithmetic, output paths, opacity. No bpy; imports convert/ only."""

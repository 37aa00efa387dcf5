"""The Blender-free core: label fields and colour tables in, OpenVDB grids and a manifest out."""

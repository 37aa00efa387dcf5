"""The add-on's properties saved in .blend files (per-atlas settings on the root, panel settings
on the scene), the structure tree and the handlers that keep them in step. Imports scene/, plan/.
"""

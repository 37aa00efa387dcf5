"""Density grids: label voxels to sparse, smoothed OpenVDB grids, in memory or chunk by chunk;
and each structure's level set (levelset.py)."""

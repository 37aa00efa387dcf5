"""An atlas's Blender scene, on bpy.data: structure objects, volume and surface materials, clip
objects, cameras, surfaces, a job's scene. Imports plan/, convert/ and compat."""

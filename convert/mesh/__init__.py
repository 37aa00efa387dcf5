"""Per-structure surface meshes: VTK surface nets, the split into structures, mesh files and the
``mesh`` command. Imports the rest of convert/."""

"""What people see in Blender: the sidebar panel and the operators. Imports every layer below."""

"""Colour tables and the structures they name: the table dialects read, every label's name and
colour, and a converted atlas's hierarchy of structures."""

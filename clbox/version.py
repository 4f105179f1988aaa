"""The version of clbox: part of every frame's hash and provenance (imported by everything, imports nothing)."""
__version__ = "0.1.0"

"""Blender interop: import a stage of ours into Blender and fix what its importer gets wrong."""

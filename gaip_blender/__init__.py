"""GAIP Mocap core: everything that does not need Blender (never imports bpy)."""

__version__ = "0.1.0"

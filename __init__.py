"""GAIP Mocap: Blender extension entry point (register/unregister only).

The repository root is the extension root. Everything bpy-free lives in gaip_blender/; operators/
and ui/ are the Blender layer. All imports are relative, as extensions require.
"""
import bpy

from . import operators, ui


def _classes():
    return operators.classes() + ui.classes()


def register():
    done = []
    try:
        for cls in _classes():
            bpy.utils.register_class(cls)
            done.append(cls)
    except Exception:
        for cls in reversed(done):  # leave Blender as it was, so enabling again can work
            bpy.utils.unregister_class(cls)
        raise


def unregister():
    for cls in reversed(_classes()):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)

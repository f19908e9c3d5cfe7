"""GAIP Mocap: Blender extension entry point (register/unregister only).

The repository root is the extension root. Everything bpy-free lives in gaip_blender/; operators/
and ui/ are the Blender layer. All imports are relative, as extensions require.

bpy and the Blender layer are imported inside register()/unregister(), not at module level: pytest
imports this file as the package above the tests, and the core tests must run without bpy.
"""


def _classes():
    from . import operators, ui
    return operators.classes() + ui.classes()


def register():
    import bpy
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
    import bpy
    for cls in reversed(_classes()):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)

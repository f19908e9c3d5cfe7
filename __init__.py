"""GAIP Mocap: Blender extension entry point (register/unregister only).

The repository root is the extension root. Everything bpy-free lives in gaip_blender/; operators/
and ui/ are the Blender layer. All imports are relative, as extensions require.

bpy and the Blender layer are imported inside register()/unregister(), not at module level: pytest
imports this file as the package above the tests, and the core tests must run without bpy.
"""


def _classes():
    from . import operators, ui
    return operators.classes() + ui.classes()


def _menus():
    from . import ui
    return ui.menus()  # [(menu type name, draw function)], e.g. the File > Import entry


def _properties():
    from . import operators, ui
    # [(bpy type name, attribute, property factory)] from each module's PROPERTIES
    return [p for m in operators.MODULES + ui.MODULES for p in getattr(m, "PROPERTIES", ())]


def _handlers():
    from . import operators
    # [(bpy.app.handlers list name, function)] from each module's HANDLERS, e.g. load_post
    return [h for m in operators.MODULES for h in getattr(m, "HANDLERS", ())]


def register():
    import bpy
    done, appended, props, hooked = [], [], [], []
    try:
        for cls in _classes():
            bpy.utils.register_class(cls)
            done.append(cls)
        for owner, attr, make in _properties():
            setattr(getattr(bpy.types, owner), attr, make())
            props.append((owner, attr))
        for menu, draw in _menus():
            getattr(bpy.types, menu).append(draw)
            appended.append((menu, draw))
        for name, fn in _handlers():
            if fn not in getattr(bpy.app.handlers, name):
                getattr(bpy.app.handlers, name).append(fn)
                hooked.append((name, fn))
    except Exception:
        for name, fn in reversed(hooked):
            getattr(bpy.app.handlers, name).remove(fn)
        for owner, attr in reversed(props):
            delattr(getattr(bpy.types, owner), attr)
        for menu, draw in reversed(appended):  # leave Blender as it was, so enabling again can work
            getattr(bpy.types, menu).remove(draw)
        for cls in reversed(done):
            bpy.utils.unregister_class(cls)
        raise


def unregister():
    import bpy
    for name, fn in reversed(_handlers()):
        if fn in getattr(bpy.app.handlers, name):
            getattr(bpy.app.handlers, name).remove(fn)
    for menu, draw in reversed(_menus()):
        getattr(bpy.types, menu).remove(draw)  # removing an entry that is not there is a no-op
    for owner, attr, _ in reversed(_properties()):
        if hasattr(getattr(bpy.types, owner), attr):
            delattr(getattr(bpy.types, owner), attr)
    for cls in reversed(_classes()):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)

"""Blender UI (panels, menu entries). Each module listed in MODULES exposes CLASSES, registered in
order, and may expose MENUS: (menu type name, draw function) pairs appended to Blender's menus."""
from . import bake_panel, panel
from . import preferences, retarget_panel
from . import live_panel

MODULES = (panel, bake_panel, retarget_panel, live_panel, preferences)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]


def menus():
    return [entry for module in MODULES for entry in getattr(module, "MENUS", ())]

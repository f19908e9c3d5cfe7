"""Blender UI (panels). Each module listed in MODULES exposes CLASSES, registered in order."""
from . import panel

MODULES = (panel,)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]

"""Blender operators (thin bpy layer over gaip_blender). Each module listed in MODULES exposes
CLASSES, a tuple of bpy classes registered in order and unregistered in reverse."""
from . import add_armature

MODULES = (add_armature,)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]

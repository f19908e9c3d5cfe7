"""Blender operators (thin bpy layer over gaip_blender). Each module listed in MODULES exposes
CLASSES, a tuple of bpy classes registered in order and unregistered in reverse."""
from . import add_armature, bake, batch_bake

MODULES = (add_armature, bake, batch_bake)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]

"""Blender operators (thin bpy layer over gaip_blender). Each module listed in MODULES exposes
CLASSES, a tuple of bpy classes registered in order and unregistered in reverse."""
from . import add_armature, bake, batch_bake
from . import retarget_rig
from . import live
from . import take_export
from . import smpl_body

MODULES = (add_armature, bake, batch_bake, retarget_rig, live, take_export, smpl_body)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]

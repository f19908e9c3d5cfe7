"""Blender operators (thin bpy layer over gaip_blender). Each module listed in MODULES exposes
CLASSES, a tuple of bpy classes registered in order and unregistered in reverse."""
from . import add_armature, add_smpl_body, bake, batch_bake, live, retarget_rig, take_export

MODULES = (add_armature, bake, batch_bake, retarget_rig, live, take_export, add_smpl_body)


def classes():
    return [cls for module in MODULES for cls in module.CLASSES]

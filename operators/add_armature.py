"""Operator "Add SMPL armature" (gaip.add_smpl_armature)."""
import bpy

from ..blender.armature import SCHEME_ITEMS, build_smpl_armature, select_only
from ..blender.mannequin_mesh import build_mannequin


class GAIP_OT_add_smpl_armature(bpy.types.Operator):
    """Add a 24-bone SMPL armature at the neutral rest pose, z-up, at the 3D cursor"""
    bl_idname = "gaip.add_smpl_armature"
    bl_label = "Add SMPL armature"
    bl_options = {'REGISTER', 'UNDO'}

    scheme: bpy.props.EnumProperty(name="Bone names", items=SCHEME_ITEMS, default='smpl',
                                   description="Naming scheme of the new armature's bones")
    name: bpy.props.StringProperty(name="Name", default="SMPL", description="Name of the new armature")
    mannequin: bpy.props.BoolProperty(name="Mannequin", default=True,
                                      description="Add a light body mesh that follows the armature")

    @classmethod
    def poll(cls, context):
        return context.mode == 'OBJECT' and context.scene is not None

    def execute(self, context):
        obj = build_smpl_armature(context.collection or context.scene.collection, self.name,
                                  self.scheme, location=context.scene.cursor.location.copy())
        if self.mannequin:
            build_mannequin(obj)
        select_only(context, obj)
        self.report({'INFO'}, f"Added SMPL armature {obj.name!r}")
        return {'FINISHED'}


CLASSES = (GAIP_OT_add_smpl_armature,)

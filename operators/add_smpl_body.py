"""Operator "Add SMPL body" (gaip.add_smpl_body): the real SMPL mesh from the user's own model file,
skinned to a new SMPL armature (blender/smpl_body_mesh.py builds it)."""
import bpy

from ..blender.armature import SCHEME_ITEMS, select_only
from ..blender.smpl_body_mesh import build_smpl_body
from ..gaip_blender.errors import GaipError
from ..gaip_blender.smpl_body import NUM_BETAS


class GAIP_OT_add_smpl_body(bpy.types.Operator):
    """Add the real SMPL body (mesh, skinning weights, shape) from an SMPL model file you obtained yourself"""
    bl_idname = "gaip.add_smpl_body"
    bl_label = "Add SMPL body"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: bpy.props.StringProperty(name="Model file", subtype='FILE_PATH', default="",
                                       description="Your SMPL model file: .npz, or .pkl of plain numpy arrays")
    filter_glob: bpy.props.StringProperty(default="*.npz;*.pkl", options={'HIDDEN'})
    betas: bpy.props.FloatVectorProperty(name="Shape", size=NUM_BETAS, default=(0.0,) * NUM_BETAS,
                                         soft_min=-3.0, soft_max=3.0,
                                         description="SMPL shape parameters (betas); all zero is the model's template")
    scheme: bpy.props.EnumProperty(name="Bone names", items=SCHEME_ITEMS, default='smpl',
                                   description="Naming scheme of the new armature's bones")
    name: bpy.props.StringProperty(name="Name", default="SMPL", description="Name of the new armature")

    @classmethod
    def poll(cls, context):
        return context.mode == 'OBJECT' and context.scene is not None

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        if not self.filepath:
            self.report({'ERROR'}, "choose your SMPL model file (.npz or .pkl)")
            return {'CANCELLED'}
        try:
            arm, body = build_smpl_body(context.collection or context.scene.collection, self.filepath,
                                        tuple(self.betas), self.name, self.scheme,
                                        location=context.scene.cursor.location.copy())
        except GaipError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        select_only(context, arm)
        self.report({'INFO'}, f"Added SMPL body {arm.name!r} ({len(body.data.vertices)} vertices)")
        return {'FINISHED'}


CLASSES = (GAIP_OT_add_smpl_body,)

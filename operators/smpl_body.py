"""Operator "Add SMPL body" (gaip.add_smpl_body): the real SMPL mesh from the user's own model file.

An SMPL armature at the shaped body's joints (J_regressor of the shaped template) carries the
mesh: one vertex group per bone with the model's skinning weights, an Armature modifier (linear
blend skinning, as SMPL without its pose blend shapes). Bakes, live capture and retargeting treat it
as any SMPL armature. The model file is remembered on both objects ("gaip_smpl_model") for the
mesh error metric (gaip_blender.metrics, `evaluate --smpl-model`).
"""
import bpy
import numpy as np

from ..gaip_blender.blender_space import smpl_to_blender
from ..gaip_blender.errors import GaipError
from ..gaip_blender.smpl_body import NUM_BETAS, load_smpl_body, shaped
from .armature import SCHEME_ITEMS, ArmatureMap, build_smpl_armature, select_only

MIN_WEIGHT = 1e-6  # SMPL's weight rows hold many exact zeros; groups get only the non-zero ones


def build_smpl_body(collection, model_path, betas=None, name="SMPL", scheme="smpl", location=(0.0, 0.0, 0.0)):
    """(armature object, mesh object) of the SMPL body with shape betas, from the user's model file.
    Raises InputError (naming the file and key) before creating anything for a bad file."""
    body = load_smpl_body(bpy.path.abspath(str(model_path)))
    verts, joints = shaped(body, betas)
    arm = build_smpl_armature(collection, name, scheme, location=location, joints=joints)
    names = ArmatureMap(arm).names
    mesh = bpy.data.meshes.new(f"{arm.name}_body")
    mesh.from_pydata(smpl_to_blender(verts).tolist(), [], body.faces.tolist())
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    for c in arm.users_collection:
        c.objects.link(obj)
    obj.parent = arm
    for j, bone in enumerate(names):
        group = obj.vertex_groups.new(name=bone)
        idx = np.flatnonzero(body.weights[:, j] > MIN_WEIGHT)
        for i, w in zip(idx.tolist(), body.weights[idx, j].tolist()):  # the API takes one weight per call
            group.add([i], w, 'REPLACE')
    obj.modifiers.new("Armature", 'ARMATURE').object = arm
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
    for o in (arm, obj):
        o["gaip_smpl_model"] = str(model_path)
        o["gaip_betas"] = [float(b) for b in (betas if betas is not None else ())]
    return arm, obj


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

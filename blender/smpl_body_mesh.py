"""The real SMPL mesh from the user's own model file, skinned to an SMPL armature (the "Add SMPL body"
operator, operators/add_smpl_body.py, calls build_smpl_body).

An SMPL armature at the shaped body's joints (J_regressor of the shaped template) carries the
mesh: one vertex group per bone with the model's skinning weights, an Armature modifier (linear
blend skinning, as SMPL without its pose blend shapes). Bakes, live capture and retargeting treat it
as any SMPL armature. The model file is remembered on both objects ("gaip_smpl_model") for the
mesh error metric (mocap_data.metrics, `evaluate --smpl-model`).
"""
import bpy
import numpy as np

from ..gaip_blender.blender_space import smpl_to_blender
from ..gaip_blender.smpl_body import load_smpl_body, shaped
from .armature import ArmatureMap, build_smpl_armature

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

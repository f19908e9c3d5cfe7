"""A mannequin mesh skinned to an SMPL armature (capsules from gaip_blender.mannequin).

The mesh is a child of the armature with an Armature modifier and one vertex group per bone
(rigid weights), so it follows any pose or Action of the armature.
"""
import bpy
import numpy as np

from ..gaip_blender import mannequin
from .armature import ArmatureMap


def build_mannequin(arm_obj, name=None):
    """Add a mannequin mesh object for an SMPL armature (any naming scheme). Returns the object."""
    amap = ArmatureMap(arm_obj)
    bones = arm_obj.data.bones
    heads = np.array([np.array(bones[n].head_local) for n in amap.names])
    tails = np.array([np.array(bones[n].tail_local) for n in amap.names])
    verts, faces, owner, _ = mannequin.build(heads, tails, scale=amap.scale)
    mesh = bpy.data.meshes.new(name or f"{arm_obj.name}_mannequin")
    mesh.from_pydata(verts.tolist(), [], faces)
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    for collection in arm_obj.users_collection:
        collection.objects.link(obj)
    obj.parent = arm_obj
    for j, bone in enumerate(amap.names):
        idx = np.flatnonzero(owner == j)
        group = obj.vertex_groups.new(name=bone)
        if idx.size:
            group.add(idx.tolist(), 1.0, 'REPLACE')
    mod = obj.modifiers.new("Armature", 'ARMATURE')
    mod.object = arm_obj
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))
    obj["gaip_mannequin"] = True
    return obj

"""The mannequin in Blender: added with the SMPL armature by default, skinned per bone, and its
evaluated vertices follow a pose: every vertex of a limb's capsule stays at the capsule radius from
that bone's posed axis (from Blender's evaluated pose bones)."""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import children  # noqa: E402
from gaip_mocap.gaip_blender import mannequin as core  # noqa: E402

ext = load_extension_package()
armature = ext.blender.armature
build_mannequin = ext.blender.mannequin_mesh.build_mannequin


def point_segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


@pytest.mark.blender
def test_operator_adds_a_skinned_mannequin_by_default_and_not_when_off(extension, empty_scene):
    assert bpy.ops.gaip.add_smpl_armature(scheme='smplx') == {'FINISHED'}
    arm = bpy.context.view_layer.objects.active
    meshes = [o for o in arm.children if o.type == 'MESH']
    assert len(meshes) == 1
    mesh = meshes[0]
    assert [m.type for m in mesh.modifiers] == ['ARMATURE'] and mesh.modifiers[0].object == arm
    assert {g.name for g in mesh.vertex_groups} == {b.name for b in arm.data.bones}
    assert bpy.ops.gaip.add_smpl_armature(mannequin=False) == {'FINISHED'}
    assert not bpy.context.view_layer.objects.active.children


@pytest.mark.blender
def test_posed_mannequin_vertices_follow_their_bones(extension, empty_scene):
    arm = armature.build_smpl_armature(empty_scene.collection, "Body", "smpl")
    arm.location = (0.3, -0.2, 0.1)
    arm.rotation_euler = (0.0, 0.0, 0.7)
    mesh_obj = build_mannequin(arm)
    rng = np.random.default_rng(4)
    aa = rng.normal(size=(24, 3))
    aa *= rng.uniform(0.3, 1.5, size=(24, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    armature.apply_smpl_pose(arm, axis_angle_to_matrix(aa), np.array([0.1, 0.9, -0.2]))
    dg = bpy.context.evaluated_depsgraph_get()
    dg.update()
    ev_arm = arm.evaluated_get(dg)
    ev_mesh = mesh_obj.evaluated_get(dg)
    me = ev_mesh.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
    finally:
        ev_mesh.to_mesh_clear()
    world = co.reshape(-1, 3) @ np.array(mesh_obj.matrix_world)[:3, :3].T + np.array(mesh_obj.matrix_world)[:3, 3]
    amap = armature.ArmatureMap(arm)
    heads = np.array([np.array(arm.matrix_world @ ev_arm.pose.bones[n].head) for n in amap.names])
    bones = arm.data.bones
    _, _, owner, parts = core.build(np.array([np.array(bones[n].head_local) for n in amap.names]),
                                    np.array([np.array(bones[n].tail_local) for n in amap.names]))
    kids = children()
    worst = {}
    moved = 0.0
    for j, name in ((18, "left forearm"), (19, "right forearm"), (16, "left upper arm"), (4, "left shin"),
                    (2, "right thigh")):
        radius = next(r for k, _, _, r in parts if k == j)
        d = point_segment_distance(world[owner == j], heads[j], heads[kids[j][0]])
        worst[name] = float(np.abs(d - radius).max())
    rest_world = np.array([np.array(arm.matrix_world @ bones[n].head_local) for n in amap.names])
    moved = np.linalg.norm(heads[20] - rest_world[20])
    assert moved > 0.1  # the pose really moved the wrist
    assert max(worst.values()) < 1e-4, worst

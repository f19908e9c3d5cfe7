"""Geometric check of the Blender side: SMPL poses put on armatures of every naming scheme (and on
armatures whose rolls, rest orientations, axes and units are not SMPL's) must give pose-bone heads,
as Blender evaluates them, equal to numpy FK mapped into Blender's frame."""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from gaip_mocap.gaip_blender import blender_space  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints, scheme_names  # noqa: E402
from blender_support import world_heads  # noqa: E402

ext = load_extension_package()
armature = ext.blender.armature
N_POSES = 50
TOL = 1e-5  # metres


def random_poses(rng, n):
    """n random poses: every joint (the root included) turned by a random angle up to 180 deg."""
    aa = rng.normal(size=(n, 24, 3))
    aa *= rng.uniform(0, math.pi, size=(n, 24, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    return axis_angle_to_matrix(aa), rng.normal(scale=0.7, size=(n, 3))


def place_object(obj, rng):
    obj.location = rng.normal(size=3)
    obj.rotation_euler = rng.uniform(-math.pi, math.pi, size=3)
    obj.scale = (1.3, 1.3, 1.3)


def randomise_rest(obj, rng):
    """Give every bone a random roll and a tail pointing anywhere (heads stay on the joints)."""
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode='EDIT')
        for eb in obj.data.edit_bones:
            d = rng.normal(size=3)
            eb.tail = np.array(eb.head) + 0.1 * d / np.linalg.norm(d)
            eb.roll = rng.uniform(-math.pi, math.pi)
        bpy.ops.object.mode_set(mode='OBJECT')




def expected_heads(obj, local, trans, smpl_to_armature):
    """numpy FK, mapped from SMPL into the armature's space, then into world space."""
    _, pos = forward_kinematics(local, trans)
    mw = np.array(obj.matrix_world)
    arm = pos @ smpl_to_armature.T
    return arm @ mw[:3, :3].T + mw[:3, 3]


def check_poses(obj, names, rng, smpl_to_armature):
    local, trans = random_poses(rng, N_POSES)
    worst = 0.0
    for t in range(N_POSES):
        armature.apply_smpl_pose(obj, local[t], trans[t])
        got = world_heads(obj, names)
        want = expected_heads(obj, local[t], trans[t], smpl_to_armature)
        worst = max(worst, np.abs(got - want).max())
    assert worst < TOL, f"worst head error {worst:.2e} m over {N_POSES} poses"
    return worst


@pytest.mark.blender
@pytest.mark.parametrize("scheme", ["smpl", "smplx", "fbx", "fbx_female"])
def test_poses_match_fk_for_every_naming_scheme(extension, empty_scene, scheme):
    rng = np.random.default_rng(len(scheme))
    obj = armature.build_smpl_armature(empty_scene.collection, "Arm", scheme)
    place_object(obj, rng)
    check_poses(obj, scheme_names(scheme), rng, blender_space.SMPL_TO_BLENDER)


@pytest.mark.blender
@pytest.mark.parametrize("scheme", ["smpl", "smplx"])
def test_poses_match_fk_with_random_rolls_and_rest_orientations(extension, empty_scene, scheme):
    rng = np.random.default_rng(7)
    obj = armature.build_smpl_armature(empty_scene.collection, "Rolled", scheme)
    randomise_rest(obj, rng)
    rolls = [b.matrix_local.to_3x3() for b in obj.data.bones]
    assert max(abs(r[0][0] - 1.0) for r in rolls) > 0.5  # the rest really is not SMPL's own
    place_object(obj, rng)
    check_poses(obj, scheme_names(scheme), rng, blender_space.SMPL_TO_BLENDER)


@pytest.mark.blender
def test_y_up_centimetre_armature_like_an_fbx_import(extension, empty_scene):
    """Bones in SMPL's own y-up axes and in cm; the object turns it upright and scales it to metres."""
    rng = np.random.default_rng(3)
    names = scheme_names("fbx")
    data = bpy.data.armatures.new("FBX")
    obj = bpy.data.objects.new("FBX", data)
    empty_scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    heads = rest_joints() * 100.0
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode='EDIT')
        root = data.edit_bones.new("root")  # an undriven parent bone, as SMPL-X add-ons have
        root.head, root.tail = (0, 0, 0), (0, 10, 0)
        bones = []
        for j, n in enumerate(names):
            eb = data.edit_bones.new(n)
            eb.head = heads[j]
            eb.tail = heads[j] + rng.normal(size=3) * 5.0
            eb.roll = rng.uniform(-math.pi, math.pi)
            bones.append(eb)
        for j, p in enumerate(PARENTS):
            bones[j].parent = bones[p] if p >= 0 else root
        bpy.ops.object.mode_set(mode='OBJECT')
    obj.rotation_euler = (math.pi / 2, 0, 0)
    obj.scale = (0.01, 0.01, 0.01)
    amap = armature.ArmatureMap(obj)
    assert amap.scheme == "fbx" and np.array_equal(amap.frame, np.eye(3))
    assert amap.scale == pytest.approx(100.0, rel=1e-6)
    check_poses(obj, names, rng, 100.0 * np.eye(3))


@pytest.mark.blender
def test_keyframed_motion_matches_fk_on_every_frame(extension, empty_scene):
    rng = np.random.default_rng(11)
    obj = armature.build_smpl_armature(empty_scene.collection, "Anim", "smplx")
    randomise_rest(obj, rng)
    local, trans = random_poses(rng, N_POSES)
    action = armature.write_smpl_action(obj, "take", local, trans, frame_start=10)
    assert obj.animation_data.action == action
    names = scheme_names("smplx")
    worst = 0.0
    for t in range(N_POSES):
        empty_scene.frame_set(10 + t)
        got = world_heads(obj, names)
        worst = max(worst, np.abs(got - expected_heads(obj, local[t], trans[t],
                                                        blender_space.SMPL_TO_BLENDER)).max())
    assert worst < TOL, f"worst head error {worst:.2e} m"


@pytest.mark.blender
def test_operator_adds_armature_at_cursor(extension, empty_scene):
    empty_scene.cursor.location = (1.0, 2.0, 3.0)
    for scheme in ("smpl", "smplx", "fbx"):
        assert bpy.ops.gaip.add_smpl_armature(scheme=scheme, name="Op") == {'FINISHED'}
        obj = bpy.context.view_layer.objects.active
        assert obj.type == 'ARMATURE' and obj.select_get()
        names = scheme_names(scheme)
        assert sorted(b.name for b in obj.data.bones) == sorted(names)
        for j, p in enumerate(PARENTS):
            parent = obj.data.bones[names[j]].parent
            assert (parent.name if parent else None) == (names[p] if p >= 0 else None)
        heads = world_heads(obj, names)
        want = blender_space.smpl_to_blender(rest_joints()) + np.array([1.0, 2.0, 3.0])
        assert np.abs(heads - want).max() < 1e-6


@pytest.mark.blender
def test_unrecognised_armature_is_a_clear_error(extension, empty_scene):
    obj = armature.build_smpl_armature(empty_scene.collection, "Arm", "smpl")
    obj.data.bones["L_Knee"].name = "knee"
    with pytest.raises(ext.gaip_blender.errors.InputError, match="no complete set of SMPL bone names"):
        armature.apply_smpl_pose(obj, np.tile(np.eye(3), (24, 1, 1)))

"""Retargeting onto other rigs in real Blender, checked geometrically: after retargeting, each limb
segment of the target (upper arm, forearm, thigh, shin, spine, neck), as Blender evaluates it,
points the same way as the SMPL segment from numpy FK, within 5 degrees.

Rigs: a Mixamo-named armature built here (T-pose and arms-down A-pose, random rolls, centimetre
bones under a 0.01-scaled object, as an FBX import gives), a Rigify rig generated from Blender's
own rigify add-on (basic human metarig; FK controls keyed, ORG bones measured), an SMPL-X add-on
style rig (root bone + pelvis, left_hip, ...) with other proportions, and a generic rig with
game-engine names through the name-matched bone map."""
import math
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_support import draw_recorded  # noqa: E402
from conftest import load_extension_package  # noqa: E402
from gaip_mocap.gaip_blender import retarget_rig as rr  # noqa: E402
from gaip_mocap.mocap_data.motion import load_smpl_motion  # noqa: E402
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import JOINT_NAMES, PARENTS, rest_joints  # noqa: E402

ext = load_extension_package()
retarget = ext.blender.retarget_apply
armature = ext.blender.armature
FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "mocap" / "cmu-daz_salsa_01_short.bvh"
TOL_DEG = 5.0
SMPL_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
GAME_NAMES = ("pelvis", "thigh_l", "thigh_r", "spine_01", "calf_l", "calf_r", "spine_02", "foot_l",
              "foot_r", "spine_03", "ball_l", "ball_r", "neck_01", "clavicle_l", "clavicle_r", "head",
              "upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r", "hand_l", "hand_r")


def motion_frames():
    """A real clip (every 4th frame) plus a few random poses with large joint angles."""
    m = load_smpl_motion(FIXTURE)
    local, trans = m.local_rots[::4], m.trans[::4]
    rng = np.random.default_rng(7)
    aa = rng.normal(size=(4, 24, 3))
    aa *= rng.uniform(0, 1.5, size=(4, 24, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    return np.concatenate([local, axis_angle_to_matrix(aa)]), np.concatenate([trans, trans[:4]])


def build_rig(collection, names, arm_down_deg=0.0, scale=1.0, unit=1.0, rng=None, extra_root=None):
    """An armature with bones `names` (22 SMPL joints' order) on SMPL-like joints; arms lowered by
    arm_down_deg, every bone with a random roll; bones in `unit`s under an object scaled 1/unit."""
    j = rest_joints()[:22].copy()
    j[:, 0] *= 1.1  # other proportions than SMPL's
    for sh, sign in ((16, 1.0), (17, -1.0)):
        down = axis_angle_to_matrix(np.array([0.0, 0.0, -sign * math.radians(arm_down_deg)]))
        for k in (sh + 2, sh + 4):
            j[k] = j[sh] + down @ (j[k] - j[sh])
    heads = scale * unit * (j - [0, j[:, 1].min() - 0.05, 0]) @ SMPL_TO_Z_UP.T
    data = bpy.data.armatures.new("Rig")
    obj = bpy.data.objects.new("Rig", data)
    obj.scale = (1.0 / unit,) * 3
    collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    kids = {0: 3, 9: 12}
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode='EDIT')
        ebs = []
        root = None
        if extra_root:
            root = data.edit_bones.new(extra_root)
            root.head, root.tail = (0, 0, 0), (0, 0, 0.2 * unit)
        for k, name in enumerate(names):
            eb = data.edit_bones.new(name)
            child = kids.get(k, next((c for c in range(22) if PARENTS[c] == k), None))
            d = heads[child] - heads[k] if child is not None else heads[k] - heads[PARENTS[k]]
            if child is None:
                d = d / np.linalg.norm(d) * 0.08 * unit
            eb.head, eb.tail = heads[k], heads[k] + d
            eb.roll = rng.uniform(-math.pi, math.pi) if rng is not None else 0.0
            ebs.append(eb)
        for k, p in enumerate(PARENTS[:22]):
            if p >= 0:
                ebs[k].parent = ebs[p]
            elif root is not None:
                ebs[k].parent = root
        bpy.ops.object.mode_set(mode='OBJECT')
    return obj


@pytest.fixture
def rigify_enabled():
    """Blender's own rigify add-on, enabled for one test (bpy 4.2 crashes at exit if left on)."""
    import addon_utils
    addon_utils.enable("rigify", default_set=True)
    yield
    addon_utils.disable("rigify", default_set=True)


def generate_rigify(scene):
    bpy.ops.object.armature_basic_human_metarig_add()
    meta = bpy.context.active_object
    bpy.ops.pose.rigify_generate()
    rig = bpy.context.active_object
    assert rig is not meta and "torso" in rig.pose.bones
    return rig


def segment_errors(obj, bone_map, plan, local, frame_start=1):
    """Worst angle (deg) per checked joint between the evaluated target segment and SMPL's."""
    mapped = set(bone_map.key)
    joints = [j for j in rr.LIMB_SEGMENTS if j in mapped and rr.smpl_segment_child(j, mapped) is not None]
    kids = [rr.smpl_segment_child(j, mapped) for j in joints]
    # the target segment spans the SMPL joints between j and its mapped child: compare like with like
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    _, pos = forward_kinematics(local)
    want = pos[:, kids] - pos[:, joints]
    want = want / np.linalg.norm(want, axis=-1, keepdims=True) @ plan.frame.T
    scene = bpy.context.scene
    worst = np.zeros(len(joints))
    for t in range(len(local)):
        scene.frame_set(frame_start + t)
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        h = {n: np.array(ev.pose.bones[n].head) for n in set(bone_map.segment.values())}
        got = np.array([h[bone_map.segment[c]] - h[bone_map.segment[j]] for j, c in zip(joints, kids)])
        got /= np.linalg.norm(got, axis=-1, keepdims=True)
        ang = np.degrees(np.arccos(np.clip(np.sum(got * want[t], -1), -1, 1)))
        worst = np.maximum(worst, ang)
    return dict(zip((JOINT_NAMES[j] for j in joints), worst))


def retarget_and_measure(obj, bone_map, method="auto"):
    local, trans = motion_frames()
    action, info = retarget.retarget_onto(obj, local, trans, bone_map, "Take", method=method)
    plan = rr.RetargetPlan(bone_map, *retarget.read_rest(obj))
    errs = segment_errors(obj, bone_map, plan, local)
    return errs, info, action, plan, local, trans


def assert_within(errs, tol=TOL_DEG):
    bad = {k: round(v, 2) for k, v in errs.items() if not v < tol}
    assert not bad, f"segments off by more than {tol} deg: {bad}"
    for part in ("left_shoulder", "right_elbow", "left_hip", "right_knee", "spine1", "neck"):
        assert part in errs, f"segment of {part} not checked"


@pytest.mark.blender
@pytest.mark.parametrize("arm_down", [0.0, 50.0])
def test_mixamo_rig_t_and_a_pose(extension, empty_scene, arm_down):
    rng = np.random.default_rng(int(arm_down))
    obj = build_rig(empty_scene.collection, ["mixamorig:" + n for n in rr.MIXAMO], arm_down,
                    scale=0.95, unit=100.0, rng=rng)
    preset, bmap = rr.detect_preset([b.name for b in obj.data.bones])
    assert preset == "mixamo"
    errs, info, action, plan, local, trans = retarget_and_measure(obj, bmap)
    assert info["method"] == "analytic"
    assert_within(errs)
    # the hips follow SMPL's pelvis, scaled to the rig's legs, in world space
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    _, pos = forward_kinematics(local, trans)
    bpy.context.scene.frame_set(3)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    hips = np.array(obj.matrix_world @ ev.pose.bones["mixamorig:Hips"].head)
    want = np.array(obj.matrix_world.to_3x3()) @ (plan.scale * plan.frame @ pos[2, 0])
    assert np.allclose(hips, want, atol=1e-4)


@pytest.mark.blender
def test_rigify_generated_rig_fk_controls(extension, empty_scene, rigify_enabled):
    rig = generate_rigify(empty_scene)
    preset, bmap = rr.detect_preset([b.name for b in rig.data.bones])
    assert preset == "rigify"
    errs, info, action, *_ = retarget_and_measure(rig, bmap)
    assert info["method"] == "evaluated"
    assert_within(errs)
    keyed = {fc.data_path.split('"')[1] for fc in _curves(rig, action)}
    assert keyed == set(bmap.key.values()) | {"torso"}  # the controls, never ORG/DEF/MCH bones
    assert all(rig.pose.bones[f"{p}_parent.{s}"]["IK_FK"] == 1.0 for p in ("upper_arm", "thigh") for s in "LR")


@pytest.mark.blender
def test_smplx_addon_rig_with_other_proportions(extension, empty_scene):
    rng = np.random.default_rng(11)
    obj = build_rig(empty_scene.collection, list(JOINT_NAMES[:22]), 30.0, scale=1.05, rng=rng, extra_root="root")
    preset, bmap = rr.detect_preset([b.name for b in obj.data.bones])
    assert preset == "smplx"
    errs, *_ = retarget_and_measure(obj, bmap)
    assert_within(errs)


@pytest.mark.blender
def test_generic_rig_through_the_edited_bone_map(extension, empty_scene):
    rng = np.random.default_rng(5)
    obj = build_rig(empty_scene.collection, list(GAME_NAMES), 40.0, scale=1.0, rng=rng, extra_root="root")
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.gaip.bone_map_auto(preset='generic') == {'FINISHED'}
    rows = {it.joint: it.bone for it in obj.gaip_bone_map}
    assert rows["left_elbow"] == "lowerarm_l" and rows["left_hand"] == ""
    obj.gaip_bone_map[JOINT_NAMES.index("spine2")].bone = ""  # the user removes a row: still works
    bmap = retarget.bone_map_for(obj, "generic")
    assert 6 not in bmap.key and bmap.key[18] == "lowerarm_l"
    errs, *_ = retarget_and_measure(obj, bmap)
    assert_within(errs)


@pytest.mark.blender
def test_operator_takes_the_motion_of_an_smpl_armature(extension, empty_scene):
    local, trans = motion_frames()
    src = armature.build_smpl_armature(empty_scene.collection, "SMPL", "smpl")
    armature.write_smpl_action(src, "Src", local, trans, frame_start=1)
    back_local, back_trans = retarget.smpl_motion_from_armature(src, 1, len(local))
    from gaip_mocap.gaip_blender.rotations import geodesic_angle
    assert np.degrees(geodesic_angle(back_local, local)).max() < 0.05
    assert np.abs(back_trans - trans).max() < 1e-4
    tgt = build_rig(empty_scene.collection, ["mixamorig:" + n for n in rr.MIXAMO], 45.0,
                    rng=np.random.default_rng(2))
    empty_scene.gaip_retarget_source = src
    bpy.context.view_layer.objects.active = tgt
    assert bpy.ops.gaip.retarget_to_rig(preset='auto') == {'FINISHED'}
    bmap = retarget.bone_map_for(tgt, "auto")
    plan = rr.RetargetPlan(bmap, *retarget.read_rest(tgt))
    assert_within(segment_errors(tgt, bmap, plan, local))


@pytest.mark.blender
def test_a_rig_without_the_needed_bones_is_a_clear_error(extension, empty_scene):
    obj = build_rig(empty_scene.collection, list(GAME_NAMES), 0.0)
    with pytest.raises(ext.gaip_blender.errors.InputError, match="mixamo"):
        retarget.bone_map_for(obj, "mixamo")


def _curves(obj, action):
    if hasattr(action, "fcurves") and not hasattr(action, "slots"):
        return action.fcurves
    from bpy_extras import anim_utils
    return anim_utils.action_get_channelbag_for_slot(action, obj.animation_data.action_slot).fcurves


@pytest.mark.blender
def test_panel_draws_source_bone_map_and_operator(extension, empty_scene):
    obj = build_rig(empty_scene.collection, list(GAME_NAMES), 0.0)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.gaip.bone_map_auto(preset='generic')
    calls = draw_recorded(bpy.types.GAIP_PT_retarget, bpy.context)
    names = [c[0] for c in calls]
    assert "template_list" in names
    ops = [c[1][0] for c in calls if c[0] == "operator_menu_enum"]
    assert ops == ["gaip.bone_map_auto", "gaip.retarget_to_rig"]

"""Retargeting SMPL motion onto other rigs (numpy side): presets, name matching, and a geometric
check on synthetic rigs whose rest poses (A-pose arms, bent elbows), rolls, axes and scale are not
SMPL's. Poses are evaluated with Blender's own pose rule (M = M_parent inv(Rest_parent) Rest Basis),
written out here in numpy; tests/blender/test_retarget_rig.py checks the same in real Blender."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import retarget_rig as rr
from gaip_mocap.gaip_blender.blender_space import SMPL_TO_BLENDER
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.mocap_data.motion import load_smpl_motion
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints
from pathlib import Path



def axis_rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    return axis_angle_to_matrix(axis / np.linalg.norm(axis) * angle)


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
TOL_DEG = 5.0


def rig_rest(arm_down_deg=0.0, elbow_bend_deg=0.0, scale=1.0, frame=SMPL_TO_BLENDER, rng=None,
             names=rr.MIXAMO):
    """A Mixamo-like rig: 22 bones on SMPL-like joints, arms lowered / elbows bent, random rolls.

    Returns (rest {name: 4x4}, parents {name: parent}, heads (22,3) armature space).
    """
    j = rest_joints()[:22].copy()
    for side, sign in ((0, 1.0), (1, -1.0)):
        sh, el, wr = 16 + side, 18 + side, 20 + side
        down = axis_rotation(np.array([0.0, 0.0, 1.0]), -sign * np.radians(arm_down_deg))
        for k in (el, wr):
            j[k] = j[sh] + down @ (j[k] - j[sh])
        bend = axis_rotation(np.array([0.0, 1.0, 0.0]), sign * np.radians(elbow_bend_deg))
        j[wr] = j[el] + bend @ (j[wr] - j[el])
    heads = scale * j @ np.asarray(frame).T
    kids = {0: 3, 9: 12}
    rest, parents = {}, {"Root": None}
    rest["Root"] = np.eye(4)
    for k, name in enumerate(names):
        child = kids.get(k, next((c for c in range(22) if PARENTS[c] == k), None))
        if child is not None:
            y = heads[child] - heads[k]
        else:
            y = heads[k] - heads[PARENTS[k]]
        y /= np.linalg.norm(y)
        x = np.cross(y, [0.3, 0.5, 0.8])
        x /= np.linalg.norm(x)
        roll = (rng.uniform(-np.pi, np.pi) if rng is not None else 0.0)
        x = axis_rotation(y, roll) @ x
        m = np.eye(4)
        m[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
        m[:3, 3] = heads[k]
        rest[name] = m
        parents[name] = names[PARENTS[k]] if PARENTS[k] >= 0 else "Root"
    return rest, parents, heads


def pose_heads(rest, parents, basis_quats, root_loc, names):
    """Blender's pose rule in numpy: armature-space posed heads of `names` for one frame."""
    posed = {}

    def mat(n):
        if n in posed:
            return posed[n]
        b = np.eye(4)
        if n in basis_quats:
            b[:3, :3] = quat_to_matrix(basis_quats[n])
        if n in root_loc:
            b[:3, 3] = root_loc[n]
        p = parents[n]
        m = rest[n] @ b if p is None else mat(p) @ np.linalg.inv(rest[p]) @ rest[n] @ b
        posed[n] = m
        return m

    return np.array([mat(n)[:3, 3] for n in names])


def random_motion(rng, n=20):
    aa = rng.normal(size=(n, 24, 3))
    aa *= rng.uniform(0, 2.0, size=(n, 24, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    trans = rng.normal(scale=0.3, size=(n, 3)) + [0.0, 1.1, 0.0]
    return axis_angle_to_matrix(aa), trans


def check_directions(plan, rest, parents, local, trans, frame):
    names = list(rr.MIXAMO)
    quats, loc = plan.solve(local, trans)
    want = rr.segment_directions(local, frame)
    kids = [rr.smpl_segment_child(j) for j in rr.LIMB_SEGMENTS]
    worst = 0.0
    for t in range(len(local)):
        heads = pose_heads(rest, parents, {n: q[t] for n, q in quats.items()},
                           {plan.key_names[plan.root_index]: loc[t]}, names)
        got = heads[kids] - heads[list(rr.LIMB_SEGMENTS)]
        got /= np.linalg.norm(got, axis=-1, keepdims=True)
        ang = np.degrees(np.arccos(np.clip(np.sum(got * want[t], -1), -1, 1)))
        worst = max(worst, ang.max())
    return worst, quats, loc


@pytest.mark.parametrize("arm_down,elbow,scale", [(0, 0, 1.0), (45, 0, 1.2), (70, 20, 0.9)])
def test_segments_point_like_smpl_on_rigs_with_other_rest_poses(arm_down, elbow, scale):
    rng = np.random.default_rng(arm_down + elbow)
    rest, parents, heads = rig_rest(arm_down, elbow, scale, rng=rng)
    bmap = rr.preset_map("mixamo", rest)
    plan = rr.RetargetPlan(bmap, rest, parents)
    assert np.allclose(plan.frame, SMPL_TO_BLENDER) and plan.scale == pytest.approx(scale, rel=1e-6)
    local, trans = random_motion(rng)
    worst, quats, loc = check_directions(plan, rest, parents, local, trans, plan.frame)
    assert worst < TOL_DEG, f"worst segment direction error {worst:.2f} deg"
    # the hips land where SMPL's pelvis is, scaled, in the armature's space
    _, pos = forward_kinematics(local, trans)
    for t in (0, len(local) - 1):
        got = pose_heads(rest, parents, {n: q[t] for n, q in quats.items()}, {"Hips": loc[t]}, ["Hips"])[0]
        assert np.allclose(got, scale * SMPL_TO_BLENDER @ pos[t, 0], atol=1e-9)


def test_a_pose_rig_is_in_a_t_pose_when_smpl_is_at_rest():
    rest, parents, _ = rig_rest(arm_down_deg=50)
    plan = rr.RetargetPlan(rr.preset_map("mixamo", rest), rest, parents)
    local = np.tile(np.eye(3), (1, 24, 1, 1))
    quats, _ = plan.solve(local)
    heads = pose_heads(rest, parents, {n: q[0] for n, q in quats.items()}, {}, list(rr.MIXAMO))
    arm = heads[18] - heads[16]
    smpl_arm = SMPL_TO_BLENDER @ (rest_joints()[18] - rest_joints()[16])
    cos = np.dot(arm, smpl_arm) / np.linalg.norm(arm) / np.linalg.norm(smpl_arm)
    assert cos > np.cos(np.radians(0.01))  # along SMPL's T-pose arm
    assert np.degrees(np.arccos(np.dot(quats["LeftArm"][0], [1, 0, 0, 0]))) * 2 == pytest.approx(50, abs=1)


def test_real_motion_on_a_y_up_rig_with_random_rolls():
    motion = load_smpl_motion(FIXTURES / "cmu-daz_salsa_01_short.bvh")
    rng = np.random.default_rng(3)
    rest, parents, _ = rig_rest(40, 10, 0.01 * 100, frame=np.eye(3), rng=rng)  # y-up (FBX-like)
    plan = rr.RetargetPlan(rr.preset_map("mixamo", rest), rest, parents)
    assert np.allclose(plan.frame, np.eye(3))
    worst, _, _ = check_directions(plan, rest, parents, motion.local_rots, motion.trans, plan.frame)
    assert worst < TOL_DEG


def test_presets_and_prefixes_are_recognised():
    names = ["mixamorig1:" + n for n in rr.MIXAMO] + ["mixamorig1:HeadTop_End"]
    preset, bmap = rr.detect_preset(names)
    assert preset == "mixamo" and bmap.key[16] == "mixamorig1:LeftArm" and 22 not in bmap.key
    from gaip_mocap.gaip_blender.skeleton import JOINT_NAMES
    preset, bmap = rr.detect_preset(["root"] + list(JOINT_NAMES))
    assert preset == "smplx" and bmap.key[0] == "pelvis" and len(bmap.key) == 24
    assert rr.detect_preset(["Bone", "Bone.001"]) == ("generic", None)


def test_name_matching_finds_a_generic_rig():
    names = ["root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head", "clavicle_l",
             "upperarm_l", "lowerarm_l", "hand_l", "clavicle_r", "upperarm_r", "lowerarm_r", "hand_r",
             "thigh_l", "calf_l", "foot_l", "ball_l", "thigh_r", "calf_r", "foot_r", "ball_r",
             "upperarm_twist_01_l", "index_01_l", "ik_foot_l"]
    parents = {"pelvis": "root", "spine_01": "pelvis", "spine_02": "spine_01", "spine_03": "spine_02"}
    m = rr.match_bone_names(names, parents)
    assert m == {0: "pelvis", 1: "thigh_l", 2: "thigh_r", 3: "spine_01", 4: "calf_l", 5: "calf_r",
                 6: "spine_02", 7: "foot_l", 8: "foot_r", 9: "spine_03", 10: "ball_l", 11: "ball_r",
                 12: "neck_01", 13: "clavicle_l", 14: "clavicle_r", 15: "head", 16: "upperarm_l",
                 17: "upperarm_r", 18: "lowerarm_l", 19: "lowerarm_r", 20: "hand_l", 21: "hand_r"}
    # Blender-style sides, and SMPL's own "Shoulder" = upper arm when there is no separate arm bone
    m = rr.match_bone_names(["Hips", "Spine", "Chest", "Neck", "Head", "Shoulder.L", "Elbow.L", "Wrist.L",
                             "Shoulder.R", "Thigh.L", "Shin.L", "Thigh.R", "Shin.R"])
    assert m[16] == "Shoulder.L" and m[18] == "Elbow.L" and m[17] == "Shoulder.R" and 13 not in m
    assert m[3] == "Chest" or m[3] == "Spine"


def test_bad_maps_are_clear_errors():
    rest, parents, _ = rig_rest()
    with pytest.raises(InputError, match="not in the armature"):
        rr.RetargetPlan(rr.BoneMap({0: "Hips", 12: "Nope"}), rest, parents)
    with pytest.raises(InputError, match="pelvis"):
        rr.RetargetPlan(rr.BoneMap({12: "Neck", 1: "LeftUpLeg", 2: "RightUpLeg"}), rest, parents)
    with pytest.raises(InputError, match="left/right"):
        rr.RetargetPlan(rr.BoneMap({0: "Hips", 12: "Neck"}), rest, parents)

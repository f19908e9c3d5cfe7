"""The bpy-free half of the Blender conversion: a numpy re-implementation of Blender's pose
evaluation (M_j = M_parent @ inv(Rest_parent) @ Rest_j @ Basis_j) must reproduce numpy FK."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import blender_space as bs
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints


def random_pose(rng, t):
    aa = rng.normal(size=(t, 24, 3))
    aa *= rng.uniform(0, np.pi, size=(t, 24, 1)) / np.linalg.norm(aa, axis=-1, keepdims=True)
    return axis_angle_to_matrix(aa), rng.normal(scale=0.5, size=(t, 3))


def rest_matrices(heads, tails, rolls):
    """Blender's bone rest matrix from head, tail and roll (bone y axis along head->tail)."""
    mats = np.zeros((len(heads), 4, 4))
    for j, (h, t, roll) in enumerate(zip(heads, tails, rolls)):
        y = (t - h) / np.linalg.norm(t - h)
        ref = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x = np.cross(y, ref)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        r = np.stack([x, y, z], axis=1) @ axis_angle_to_matrix(np.array([0.0, roll, 0.0]))
        mats[j, :3, :3], mats[j, :3, 3], mats[j, 3, 3] = r, h, 1.0
    return mats


def evaluate_heads(rest, quats, root_loc, parents):
    """Posed bone heads the way Blender computes them (armature space)."""
    t = quats.shape[0]
    basis = np.tile(np.eye(4), (t, len(parents), 1, 1))
    basis[..., :3, :3] = quat_to_matrix(quats)
    basis[:, 0, :3, 3] = root_loc
    posed = np.empty_like(basis)
    for j, p in enumerate(parents):
        if p < 0:
            posed[:, j] = rest[j] @ basis[:, j]
        else:
            posed[:, j] = posed[:, p] @ np.linalg.inv(rest[p]) @ rest[j] @ basis[:, j]
    return posed[..., :3, 3]


def test_heads_match_fk_with_random_rolls_and_rest_orientations():
    rng = np.random.default_rng(0)
    heads, tails = bs.rest_bone_layout()
    tails = heads + rng.normal(size=heads.shape) * 0.1  # rest orientations nothing like SMPL's
    rest = rest_matrices(heads, tails, rng.uniform(-np.pi, np.pi, 24))
    local, trans = random_pose(rng, 60)
    frame, scale = bs.frame_from_rest(rest[:, :3, 3])
    assert np.array_equal(frame, bs.SMPL_TO_BLENDER) and scale == pytest.approx(1.0)
    q = bs.pose_bone_quaternions(local, rest[:, :3, :3], frame)
    loc = bs.root_bone_locations(trans, rest[0, :3, :3], frame, scale)
    got = evaluate_heads(rest, q, loc, PARENTS)
    _, pos = forward_kinematics(local, trans)
    assert np.abs(got - bs.smpl_to_blender(pos)).max() < 1e-9


def test_y_up_centimetre_armature_is_recognised_and_posed():
    """An FBX-style rest: SMPL's own y-up axes in armature space, in centimetres."""
    rng = np.random.default_rng(1)
    heads = rest_joints() * 100.0
    tails = heads + rng.normal(size=heads.shape)
    rest = rest_matrices(heads, tails, np.zeros(24))
    frame, scale = bs.frame_from_rest(heads)
    assert np.array_equal(frame, np.eye(3)) and scale == pytest.approx(100.0)
    local, trans = random_pose(rng, 10)
    q = bs.pose_bone_quaternions(local, rest[:, :3, :3], frame)
    got = evaluate_heads(rest, q, bs.root_bone_locations(trans, rest[0, :3, :3], frame, scale), PARENTS)
    _, pos = forward_kinematics(local, trans)
    assert np.abs(got / 100.0 - pos).max() < 1e-9


def test_frame_fit_recovers_an_arbitrary_rotation():
    r = axis_angle_to_matrix(np.array([0.3, -1.1, 0.4]))
    a, s = bs.frame_from_rest(2.0 * rest_joints() @ r.T + np.array([1.0, 2.0, 3.0]))
    assert np.allclose(a, r, atol=1e-12) and s == pytest.approx(2.0)


def test_driven_ancestors_skip_undriven_bones():
    names = [f"b{j}" for j in range(24)]
    parents = {"root": None, "b0": "root"}
    for j, p in enumerate(PARENTS[1:], start=1):
        parents[f"b{j}"] = f"b{p}"
    parents["twist"], parents["b18"] = "b16", "twist"  # an extra bone between shoulder and elbow
    anc = bs.driven_ancestors(parents, names)
    assert anc[0] == -1 and anc[18] == 16 and list(anc[1:]) == list(PARENTS[1:])


def test_make_continuous_removes_sign_flips_without_changing_rotations():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(50, 3, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    signs = rng.choice([-1.0, 1.0], size=(50, 3, 1))
    out = bs.make_continuous(q * signs)
    assert np.allclose(np.abs(out), np.abs(q))
    assert np.allclose(quat_to_matrix(out), quat_to_matrix(q))
    smooth = np.cumsum(rng.normal(scale=0.05, size=(50, 4)), axis=0) + [1, 0, 0, 0]
    smooth /= np.linalg.norm(smooth, axis=-1, keepdims=True)
    flipped = smooth * rng.choice([-1.0, 1.0], size=(50, 1))
    assert np.all(np.sum(bs.make_continuous(flipped)[1:] * bs.make_continuous(flipped)[:-1], -1) > 0)


def test_rest_layout_bones_have_length_and_point_at_children():
    heads, tails = bs.rest_bone_layout()
    assert np.all(np.linalg.norm(tails - heads, axis=-1) > 0.02)
    assert np.allclose(tails[0], heads[3]) and np.allclose(tails[18], heads[20])
    assert np.allclose(heads, bs.smpl_to_blender(rest_joints()))
    assert heads[15, 2] > heads[0, 2] > heads[7, 2]  # z is up in Blender


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="T,24,3,3"):
        bs.pose_bone_quaternions(np.eye(3)[None].repeat(23, 0)[None], np.eye(3)[None].repeat(24, 0))
    with pytest.raises(ValueError, match="T,3"):
        bs.root_bone_locations(np.zeros(3), np.eye(3))

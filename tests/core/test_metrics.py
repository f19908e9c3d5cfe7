"""Metrics with known answers (docs/references.md#metrics)."""
import numpy as np
import pytest

from gaip_mocap.mocap_data import metrics
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, normalize
from gaip_mocap.gaip_blender.skeleton import IGNORED_JOINTS


def random_pose(num, rng):
    aa = rng.normal(scale=0.4, size=(num, 24, 3))
    return axis_angle_to_matrix(aa)


def rot_deg(axis, deg):
    return axis_angle_to_matrix(normalize(np.asarray(axis, float)) * np.radians(deg))


def test_identical_poses_have_zero_error():
    pose = random_pose(10, np.random.default_rng(0))
    m = metrics.sequence_metrics(pose, pose)
    assert m["sip_deg"] == pytest.approx(0, abs=1e-6)
    assert m["ang_deg"] == pytest.approx(0, abs=1e-6)
    assert m["pos_cm"] == pytest.approx(0, abs=1e-9)
    assert m["mesh_cm"] is None


def descendants(joint):
    from gaip_mocap.gaip_blender.skeleton import PARENTS
    out = {joint}
    for j, p in enumerate(PARENTS):
        if p in out:
            out.add(j)
    return sorted(out)


@pytest.mark.parametrize("seed", range(5))
def test_ten_degrees_about_any_axis_is_ten_degrees(seed):
    rng = np.random.default_rng(seed)
    gt = random_pose(8, rng)
    r10 = rot_deg(rng.normal(size=3), 10.0)
    pred = gt.copy()
    for j in (1, 2, 3):  # the root's children: every non-root global rotation turns by 10 degrees
        pred[:, j] = r10 @ gt[:, j]
    m = metrics.sequence_metrics(pred, gt)
    assert m["sip_deg"] == pytest.approx(10.0, abs=1e-6)
    assert m["ang_deg"] == pytest.approx(10.0 * 23 / 24, abs=1e-6)
    # one shoulder turned 10 degrees locally: it and its 3 descendants err by 10 degrees
    pred = gt.copy()
    pred[:, 16] = gt[:, 16] @ r10
    m = metrics.sequence_metrics(pred, gt)
    assert m["sip_deg"] == pytest.approx(10.0 / 4, abs=1e-6)
    assert m["ang_deg"] == pytest.approx(10.0 * 4 / 24, abs=1e-6)


def test_ignored_joints_and_root_orientation_do_not_count():
    # TransPose's evaluator sets the ignored joints, the root among them, to identity in local space
    rng = np.random.default_rng(1)
    gt = random_pose(5, rng)
    pred = gt.copy()
    pred[:, list(IGNORED_JOINTS)] = random_pose(5, rng)[:, list(IGNORED_JOINTS)]
    m = metrics.sequence_metrics(pred, gt)
    assert m["ang_deg"] == pytest.approx(0, abs=1e-6) and m["pos_cm"] == pytest.approx(0, abs=1e-9)


def test_root_offset_does_not_change_aligned_position_error():
    rng = np.random.default_rng(2)
    gt, pred = random_pose(6, rng), random_pose(6, rng)
    base = metrics.position_errors(pred, gt)
    offset = rng.normal(size=(6, 3))  # a different rigid offset of the root in every frame
    moved = metrics.position_errors(pred, gt, trans_p=offset)
    assert base.mean() > 0.01
    assert np.allclose(moved, base, atol=1e-12)


def test_position_error_is_geometric():
    rng = np.random.default_rng(3)
    gt = random_pose(4, rng)
    gt[:, 0] = np.eye(3)  # the evaluator ignores the root's orientation anyway
    pred = gt.copy()
    pred[:, 3] = rot_deg([0, 1, 0], 10.0) @ gt[:, 3]  # the upper body turns 10 degrees about vertical
    joints = metrics.joint_positions(gt)
    moved = descendants(3)
    # each joint above spine1 moves along a chord: 2 * (horizontal distance to spine1) * sin(5 deg)
    hdist = np.linalg.norm((joints - joints[:, 3:4])[..., [0, 2]], axis=-1)
    expect = np.zeros_like(hdist)
    expect[:, moved] = 2 * hdist[:, moved] * np.sin(np.radians(5.0))
    got = metrics.position_errors(pred, gt)
    assert np.allclose(got, expect, atol=1e-9)
    assert metrics.sequence_metrics(pred, gt)["pos_cm"] == pytest.approx(100 * expect.mean())


def test_constant_acceleration_has_zero_jitter_and_cubic_has_known_jitter():
    fps = 60.0
    t = np.arange(120) / fps
    p0, v, a = np.array([0.1, 1.0, -0.2]), np.array([0.5, -1, 2]), np.array([3.0, -9.81, 1.0])
    traj = p0 + v * t[:, None] + 0.5 * a * t[:, None] ** 2
    joints = np.repeat(traj[:, None], 24, axis=1)
    assert metrics.jitter_of_positions(joints, fps) == pytest.approx(0.0, abs=1e-6)
    c = np.array([0.0, 2.0, 0.0])  # p = c t^3 -> third derivative 6c
    cubic = np.repeat((c * t[:, None] ** 3)[:, None], 24, axis=1)
    assert metrics.jitter_of_positions(cubic, fps) == pytest.approx(12.0, rel=1e-6)


def test_jitter_reported_in_hundreds_of_m_per_s3():
    rng = np.random.default_rng(4)
    pose = random_pose(30, rng)
    m = metrics.sequence_metrics(pose, pose, fps=60)
    raw = metrics.jitter_of_positions(metrics.joint_positions(pose), 60)
    assert m["jitter"] == pytest.approx(raw / 100)


def test_aggregate_means_of_sequence_means():
    seqs = [{"sip_deg": 1.0, "ang_deg": 2.0, "pos_cm": 3.0, "jitter": 4.0, "mesh_cm": None},
            {"sip_deg": 3.0, "ang_deg": 4.0, "pos_cm": 5.0, "jitter": 6.0, "mesh_cm": None}]
    agg = metrics.aggregate(seqs)
    assert agg["sip_deg"] == {"mean": 2.0, "std": 1.0}
    assert agg["mesh_cm"] is None


def toy_smpl(path, rng, posedirs=False):
    """A 72-vertex stand-in for an SMPL .npz: 3 vertices per joint, one of them on the joint."""
    from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints

    joints = rest_joints()
    verts = np.repeat(joints, 3, axis=0) + np.concatenate(
        [np.zeros((24, 1, 3)), rng.normal(scale=0.05, size=(24, 2, 3))], axis=1).reshape(72, 3)
    weights = np.repeat(np.eye(24), 3, axis=0)
    jreg = np.zeros((24, 72))
    jreg[np.arange(24), np.arange(24) * 3] = 1.0
    extra = {"posedirs": rng.normal(scale=0.01, size=(72, 3, 207))} if posedirs else {}
    np.savez(path, v_template=verts, weights=weights, J_regressor=jreg,
             kintree_table=np.stack([np.where(PARENTS < 0, 2 ** 32 - 1, PARENTS), np.arange(24)]), **extra)
    return verts


def test_mesh_error_matches_rigid_skinning(tmp_path):
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints
    from gaip_mocap.mocap_data.smpl_mesh import load_smpl_model, skin

    rng = np.random.default_rng(6)
    verts = toy_smpl(tmp_path / "toy.npz", rng)
    model = load_smpl_model(tmp_path / "toy.npz")
    gt = metrics._masked(random_pose(5, rng))
    pred = gt.copy()
    pred[:, 16] = gt[:, 16] @ rot_deg([0, 0, 1], 10.0)
    # independent answer: each vertex moves rigidly with its joint (FK of our skeleton)
    joints = rest_joints()
    offsets = np.array([joints[j] - (joints[p] if p >= 0 else 0) for j, p in enumerate(PARENTS)])

    def rigid(pose):
        glob, pos = forward_kinematics(pose, offsets=offsets)
        owner = np.repeat(np.arange(24), 3)
        return pos[:, owner] + np.einsum("tvij,vj->tvi", glob[:, owner], verts - joints[owner]), pos

    vt, jt = rigid(gt)
    vp, jp = rigid(pred)
    got_v, got_j = skin(model, gt)
    assert np.allclose(got_v, vt, atol=1e-12) and np.allclose(got_j, jt, atol=1e-12)
    expect = np.linalg.norm(vp + (jt[:, :1] - jp[:, :1]) - vt, axis=-1).mean() * 100
    assert expect > 0.5
    assert metrics.mesh_error(pred, gt, tmp_path / "toy.npz", frames_per_block=2) == pytest.approx(expect)
    assert metrics.sequence_metrics(pred, gt, smpl_model=model)["mesh_cm"] == pytest.approx(expect)


def test_mesh_error_zero_for_same_pose_even_with_pose_blend_shapes(tmp_path):
    rng = np.random.default_rng(7)
    toy_smpl(tmp_path / "toy.npz", rng, posedirs=True)
    pose = random_pose(4, rng)
    assert metrics.mesh_error(pose, pose, tmp_path / "toy.npz") == pytest.approx(0, abs=1e-12)


def test_mesh_error_unavailable_without_model_and_never_zero(tmp_path):
    from gaip_mocap.gaip_blender.errors import InputError

    pose = random_pose(3, np.random.default_rng(5))
    assert metrics.mesh_error(pose, pose) is None
    assert metrics.aggregate([metrics.sequence_metrics(pose, pose)])["mesh_cm"] is None
    (tmp_path / "basicModel_neutral.pkl").write_bytes(b"x")
    with pytest.raises(InputError, match="only .npz"):
        metrics.mesh_error(pose, pose, smpl_model=tmp_path / "basicModel_neutral.pkl")

"""The live path's one-frame arithmetic on Python floats (gaip_blender.frame_math) gives numpy's numbers:
the products and rotations themselves, one frame's forward kinematics against the batched one, and one
leg's IK (foot_lock._reach_frame) against the whole-take IK (_reach_rows), targets out of reach included."""
import numpy as np

from gaip_mocap.gaip_blender import foot_lock as fl
from gaip_mocap.gaip_blender import frame_math as fm
from gaip_mocap.gaip_blender.fk import root_relative_joints
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix


def _rotations(num, seed, scale=0.8):
    return axis_angle_to_matrix(np.random.default_rng(seed).normal(0.0, scale, size=(num, 3)))


def test_products_and_vectors_match_numpy():
    a, b = _rotations(2, 0) * np.array([1.0, 2.0, 0.5])        # not rotations: a general 3x3 product
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(fm.mm(a.tolist(), b.tolist()), a @ b, atol=1e-15)
    np.testing.assert_allclose(fm.mtm(a.tolist(), b.tolist()), a.T @ b, atol=1e-15)
    np.testing.assert_allclose(fm.mv(a.tolist(), tuple(v)), a @ v, atol=1e-15)
    np.testing.assert_allclose(fm.cross(tuple(v), (1.0, 0.5, -0.25)), np.cross(v, [1.0, 0.5, -0.25]), atol=1e-15)
    u, n = fm.unit(tuple(v))
    assert abs(n - np.linalg.norm(v)) < 1e-15 and abs(fm.norm(u) - 1.0) < 1e-15


def test_rodrigues_and_rotation_between_match_the_matrix_forms():
    rng = np.random.default_rng(1)
    for _ in range(20):
        aa = rng.normal(0.0, 1.0, size=3)
        angle = float(np.linalg.norm(aa))
        np.testing.assert_allclose(fm.rodrigues(tuple(aa / angle), angle), axis_angle_to_matrix(aa), atol=1e-14)
        a, b = rng.normal(size=3), rng.normal(size=3)
        turn = np.array(fm.rotation_between(tuple(a), tuple(b)))
        np.testing.assert_allclose(turn @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
        np.testing.assert_allclose(turn.T @ turn, np.eye(3), atol=1e-12)


def test_one_frame_forward_kinematics_equals_the_batched_one():
    pose = axis_angle_to_matrix(np.random.default_rng(2).normal(0.0, 0.6, size=(8, 24, 3)))
    whole = root_relative_joints(pose)                               # level-wise numpy
    frames = np.stack([root_relative_joints(p) for p in pose])       # one frame at a time
    np.testing.assert_allclose(frames, whole, atol=1e-14)
    np.testing.assert_allclose(root_relative_joints(pose[0].astype(np.float32)), whole[0], atol=1e-6)
    assert np.abs(whole[:, 1:]).min(axis=0).max() > 0.01             # the joints actually moved apart


def test_one_leg_ik_equals_the_whole_take_ik_in_and_out_of_reach():
    rng = np.random.default_rng(3)
    pose = axis_angle_to_matrix(rng.normal(0.0, 0.3, size=(12, 24, 3)))
    pose[:, [4, 5]] = axis_angle_to_matrix(np.stack([rng.uniform(0.2, 1.0, 12), np.zeros(12), np.zeros(12)], -1))[:, None]
    legs = np.tile([0, 1], 6)
    chains = [fl._frame_chain(p.tolist(), leg)[1] for p, leg in zip(pose, legs)]
    hips, feet = np.array([c[0] for c in chains]), np.array([c[3] for c in chains])
    down = (feet - hips) / np.linalg.norm(feet - hips, axis=-1, keepdims=True)
    # half the targets a few cm from the foot towards the hip (in reach), half 30 cm past it (the heel lifts)
    far = np.arange(12) % 4 >= 2
    targets = feet + np.where(far[:, None], 0.3, -0.04) * down + 0.02 * rng.normal(size=(12, 3))
    whole = pose.copy()
    fl._reach_rows(whole, np.arange(12), legs, targets)
    for t, leg in enumerate(legs):
        hip, knee, ankle, _ = fl.LEGS[leg]
        got = fl._reach_frame(fl._frame_chain(pose[t].tolist(), leg), tuple(targets[t]))
        np.testing.assert_allclose(np.array(got), whole[t, [hip, knee, ankle]], atol=1e-12)
    def ankle_world(p, leg):
        return fl._frame_chain(p.tolist(), leg)[0][3]
    turned = [np.abs(np.subtract(ankle_world(whole[t], leg), ankle_world(pose[t], leg))).max() > 1e-6
              for t, leg in enumerate(legs)]
    assert turned == far.tolist()              # the far targets rolled the foot, the near ones did not

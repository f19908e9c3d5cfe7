"""Foot lock (gaip_blender.foot_lock): the leg IK lands the foot joint on its target without touching
anything above the hips, a locked foot stands still in the world and eases in and out, a whole take
locks exactly as the live stream does, and the engine keys the locked legs with their own joints."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import foot_lock as fl
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.fk import forward_kinematics, root_relative_joints
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS

from onnx_fixture import random_take, tiny_model, tiny_pair  # noqa: F401


def walking_pose(num, seed=0):
    """Random poses with bent knees and swinging hips (local rotations, float64)."""
    rng = np.random.default_rng(seed)
    aa = rng.normal(0, 0.15, size=(num, 24, 3))
    t = np.arange(num)[:, None]
    aa[:, 1, 0] = 0.5 * np.sin(t[:, 0] / 9.0)          # hips swing
    aa[:, 2, 0] = -0.5 * np.sin(t[:, 0] / 9.0)
    aa[:, 4, 0] = 0.4 + 0.3 * np.sin(t[:, 0] / 7.0)    # knees bent, flexing
    aa[:, 5, 0] = 0.4 + 0.3 * np.cos(t[:, 0] / 7.0)
    return axis_angle_to_matrix(aa)


def test_reach_puts_the_foot_on_the_target_and_leaves_the_rest_alone():
    pose = walking_pose(50)
    rng = np.random.default_rng(1)
    before = root_relative_joints(pose)
    glob_before, _ = forward_kinematics(pose)
    for leg, (hip, knee, ankle, foot) in enumerate(fl.LEGS):
        # a reachable target: where the ankle goes with the hip turned and the knee flexed a little more
        moved = pose.copy()
        moved[:, hip] = moved[:, hip] @ axis_angle_to_matrix(rng.normal(0, 0.15, size=(50, 3)))
        flex = np.zeros((50, 3))
        flex[:, 0] = rng.uniform(0.0, 0.3, size=50)
        moved[:, knee] = axis_angle_to_matrix(flex) @ moved[:, knee]
        target = root_relative_joints(moved)[:, ankle] + before[:, foot] - before[:, ankle]
        out = pose.copy()
        fl.reach(out, leg, target, np.arange(50))
        after = root_relative_joints(out)
        np.testing.assert_allclose(after[:, foot], target, atol=1e-9)
        rest = [j for j in range(24) if j not in (hip, knee, ankle)]
        np.testing.assert_array_equal(out[:, rest], pose[:, rest])       # only this leg's three rotations
        other_leg = fl.LEGS[1 - leg]
        np.testing.assert_allclose(after[:, list(other_leg)], before[:, list(other_leg)], atol=1e-12)
        glob_after, _ = forward_kinematics(out)
        np.testing.assert_allclose(glob_after[:, ankle], glob_before[:, ankle], atol=1e-9)  # ankle's world orientation
        # the knee only flexes about its own x axis: new = R_x(angle) @ old in the thigh's frame
        delta = out[:, knee] @ np.swapaxes(pose[:, knee], -1, -2)
        np.testing.assert_allclose(delta[:, 0], np.tile([1.0, 0.0, 0.0], (50, 1)), atol=1e-9)
        assert np.abs(after[:, foot] - before[:, foot]).max() > 0.02


def _longest(pose, leg):
    """The longest hip-ankle distance the knee's hinge (its parent's x axis) allows, sampled."""
    (_, gh, _, _), (ph, pk, pa, _) = fl.leg_chain(pose, leg)
    angles = np.linspace(-np.pi, np.pi, 20001)
    return np.array([np.linalg.norm((pk - ph)[i] + np.einsum("kij,j->ki", axis_angle_to_matrix(
        gh[i, :, 0] * angles[:, None]), (pa - pk)[i]), axis=-1).max() for i in range(len(pose))])


def test_a_target_past_the_straight_leg_lifts_the_heel_to_reach_it():
    pose = walking_pose(5)
    leg, (hip, knee, ankle, foot) = 0, fl.LEGS[0]
    before = root_relative_joints(pose)
    longest = _longest(pose, leg)
    # the foot where it would be with the ankle 3 cm past the straightened leg: reachable only on the toes
    away = before[:, ankle] - before[:, hip]
    far = before[:, hip] + away / np.linalg.norm(away, axis=-1, keepdims=True) * (longest + 0.03)[:, None] \
        + before[:, foot] - before[:, ankle]
    out = pose.copy()
    fl.reach(out, leg, far, np.arange(5))
    after = root_relative_joints(out)
    np.testing.assert_allclose(after[:, foot], far, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(after[:, ankle] - after[:, hip], axis=-1), longest, atol=1e-6)
    heel_before, heel_after = before[:, ankle] - before[:, foot], after[:, ankle] - after[:, foot]
    np.testing.assert_allclose(np.linalg.norm(heel_after, axis=-1), np.linalg.norm(heel_before, axis=-1), atol=1e-9)
    assert (np.linalg.norm(heel_after - heel_before, axis=-1) > 0.01).all()   # the foot rolled


def test_an_unreachable_target_points_the_straight_leg_and_the_foot_at_it():
    pose = walking_pose(5)
    leg, (hip, knee, ankle, foot) = 0, fl.LEGS[0]
    before = root_relative_joints(pose)
    far = before[:, hip] + np.array([0.0, -5.0, 0.0])
    out = pose.copy()
    fl.reach(out, leg, far, np.arange(5))
    after = root_relative_joints(out)
    reached = np.linalg.norm(after[:, ankle] - after[:, hip], axis=-1)
    np.testing.assert_allclose(reached, _longest(pose, leg), atol=1e-6)     # the hinge stretched fully
    down = np.array([0.0, -1.0, 0.0])
    for a, b in ((hip, ankle), (ankle, foot)):                                # leg, then foot, at the target
        d = after[:, b] - after[:, a]
        np.testing.assert_allclose(d / np.linalg.norm(d, axis=-1, keepdims=True), np.tile(down, (5, 1)), atol=1e-6)


def sliding_take(num=120, seed=0, slide=0.001):
    """A pose whose feet slide forward `slide` m a frame with the root, in contact from frame 20 to 79."""
    pose = walking_pose(num, seed)
    pose[:] = pose[:1]                                        # the body holds one pose
    trans = np.zeros((num, 3))
    trans[:, 2] = slide * np.arange(num)                      # so the feet slide with the root
    contact = np.zeros((num, 2), np.float32)
    contact[20:80] = 1.0
    return pose, trans, contact


def world_feet(pose, trans):
    return REST_OFFSETS[0] + trans[:, None] + root_relative_joints(pose)[:, [10, 11]]


def test_a_locked_foot_stands_still_and_eases_in_and_out():
    pose, trans, contact = sliding_take()
    ease, release = fl.DEFAULT_EASE, fl.DEFAULT_RELEASE
    locked = fl.lock_take(pose, trans, contact, max_slide=10.0)
    free, held = world_feet(pose, trans), world_feet(locked, trans)
    np.testing.assert_allclose(held[:20], free[:20], atol=1e-12)          # before contact: the pose's own
    still = held[20 + ease:80]
    np.testing.assert_allclose(still, np.broadcast_to(held[20 + ease], still.shape), atol=1e-9)
    np.testing.assert_allclose(held[80 + release:], free[80 + release:], atol=1e-12)   # eased back out
    np.testing.assert_allclose(held[20], free[20], atol=1e-12)           # landing: no jump
    step = np.linalg.norm(np.diff(held, axis=0), axis=-1)
    assert step[:79].max() <= 0.001 + 1e-12               # landing never outruns the pose's own foot
    residual = np.linalg.norm(held[79] - free[79], axis=-1).max()      # what the release has to catch up
    assert residual > 0.05
    assert step.max() < 0.001 + 1.6 * residual / (release + 1)        # smoothstep peaks at 1.5x the mean
    speed_change = np.linalg.norm(np.diff(held, 2, axis=0), axis=-1)
    assert speed_change.max() < 6.5 * residual / (release + 1) ** 2    # no velocity step, only the ease


def test_a_foot_that_slides_too_far_is_released():
    pose, trans, contact = sliding_take()
    locked = fl.lock_take(pose, trans, contact, max_slide=0.03)
    held, free = world_feet(locked, trans), world_feet(pose, trans)
    gap = np.linalg.norm(held - free, axis=-1)
    assert 0.02 < gap.max() <= 0.03 + 0.0011             # let go once the pose's foot is 3 cm away
    assert (gap[20:80] < 1e-9).any(axis=0).all()          # and it let go: the feet rejoin the pose in contact


def test_bad_thresholds_are_refused():
    with pytest.raises(ValueError, match="off < on"):
        fl.LockState(on=0.4, off=0.5)


def test_a_take_locks_as_the_stream_does():
    pose, trans, contact = sliding_take(150, 3)
    rng = np.random.default_rng(3)
    contact = np.clip(contact + rng.uniform(-0.3, 0.3, size=contact.shape), 0, 1).astype(np.float32)
    take = fl.lock_take(pose, trans, contact)
    stream = fl.StreamLock()
    live = np.stack([stream.step(p, t, c) for p, t, c in zip(pose, trans, contact)])
    np.testing.assert_allclose(live, take, atol=1e-12)
    assert np.abs(take - pose).max() > 1e-3


def test_no_contact_returns_the_pose_itself():
    pose, trans, contact = sliding_take(40)
    assert fl.lock_take(pose, trans, np.zeros_like(contact)) is pose


def _contact_from_the_shank_sensors(engine):
    """Deterministic, smooth contacts per frame (the sign of the lower-leg sensors' x acceleration), so
    the tiny translation graph's near-constant 0.5 gets real locks to make."""
    run = engine.translation.run

    def patched(ori, acc, joints):
        c, v = run(ori, acc, joints)
        return (acc[..., 2:4, 0] > 0).astype(np.float32), v
    engine.translation.run = patched


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_the_engine_keys_the_locked_legs_with_their_own_joints(tiny_pair, mode):  # noqa: F811
    # one pass: the patched contacts are not mirror-symmetric, so the mirror mean would average them to 0.5
    engine, raw = Engine(*tiny_pair[:2], mirror=False), Engine(*tiny_pair[:2], foot_lock=False, mirror=False)
    for e in (engine, raw):
        _contact_from_the_shank_sensors(e)
    ori, acc = random_take(200, 2)
    sol, ref = engine.solve(ori, acc, mode=mode), raw.solve(ori, acc, mode=mode)
    np.testing.assert_allclose(sol.trans, ref.trans, atol=1e-9)       # the root is not touched
    assert np.abs(sol.pose - ref.pose).max() > 1e-3
    np.testing.assert_allclose(sol.joints, root_relative_joints(sol.pose), atol=1e-5)
    expect = fl.lock_take(ref.pose, ref.trans, ref.contact)
    np.testing.assert_allclose(sol.pose, expect, atol=1e-6)


def test_the_live_stream_locks_as_the_online_solve(tiny_pair):  # noqa: F811
    engine = Engine(*tiny_pair[:2])
    _contact_from_the_shank_sensors(engine)
    ori, acc = random_take(120, 5)
    ori, acc = ori.astype(np.float32), acc.astype(np.float32)
    whole = engine.solve(ori, acc, mode="online")
    stream, poses, joints = engine.stream(), [], []
    for t in range(len(ori)):
        p = stream.push(ori[t], acc[t])
        if p is not None:
            poses.append(p)
            joints.append(stream.last_joints)
    poses += stream.flush()
    np.testing.assert_allclose(np.array(poses), whole.pose, atol=1e-5)
    np.testing.assert_allclose(np.array(joints), whole.joints[:len(joints)], atol=1e-5)
    assert np.abs(whole.pose - Engine(*tiny_pair[:2], foot_lock=False).solve(ori, acc, mode="online").pose).max() > 0

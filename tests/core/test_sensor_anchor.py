"""Sensor anchoring (gaip_blender/sensor_anchor.py), checked geometrically with numpy forward kinematics."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import online_protocol as op
from gaip_mocap.gaip_blender import sensor_anchor as sa
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle, matrix_to_axis_angle
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, PARENTS

ANCHORED = [18, 19, 4, 5, 15]


def _pose(num, seed=0, spread=0.4):
    rng = np.random.default_rng(seed)
    return axis_angle_to_matrix(rng.normal(0.0, spread, (num, 24, 3)))


def _below(joints):
    """Every joint that has one of `joints` above it (or is one)."""
    out = set(joints)
    for j in range(24):
        p = j
        while p >= 0:
            if p in joints:
                out.add(j)
                break
            p = PARENTS[p]
    return out


def _measured(pose, turn):
    """The sensor bones' orientations: the pose's own world orientations turned by `turn` (6,3) axis-angles
    (per sensor, the same on every frame), so anchoring has a known target."""
    glob, _ = forward_kinematics(pose)
    return glob[:, list(IMU_JOINTS)] @ axis_angle_to_matrix(np.broadcast_to(turn, (len(pose), 6, 3)))


def test_anchored_bones_take_the_measured_orientation_and_nothing_above_moves():
    pose = _pose(40)
    turn = np.random.default_rng(1).normal(0.0, 0.15, (6, 3))
    ori = _measured(pose, turn)
    out = sa.anchor(pose, ori, 1.0)
    g_in, _ = forward_kinematics(pose)
    g_out, _ = forward_kinematics(out)
    # each sensor bone is where its sensor says (the turn is constant, so its smoothing changes nothing)
    for s, j in enumerate(IMU_JOINTS[:5]):
        assert np.degrees(geodesic_angle(g_out[:, j], ori[:, s])).max() < 1e-6, j
    # the root and every joint not below an anchored one keep their world orientation
    untouched = [j for j in range(24) if j not in _below(ANCHORED)]
    assert np.abs(g_out[:, untouched] - g_in[:, untouched]).max() < 1e-9
    # only the anchored joints' own local rotations change: hands, feet and the rest follow their bone
    others = [j for j in range(24) if j not in ANCHORED]
    assert np.abs(out[:, others] - pose[:, others]).max() < 1e-12
    assert np.degrees(geodesic_angle(out[:, ANCHORED], pose[:, ANCHORED])).min() > 1.0


def test_strength_moves_that_share_of_the_way_along_the_geodesic():
    pose = _pose(30, seed=2)
    ori = _measured(pose, np.random.default_rng(3).normal(0.0, 0.2, (6, 3)))
    g_in, _ = forward_kinematics(pose)
    g_half, _ = forward_kinematics(sa.anchor(pose, ori, 0.5))
    for s, j in enumerate(IMU_JOINTS[:5]):
        whole = geodesic_angle(g_in[:, j], ori[:, s])
        assert np.allclose(geodesic_angle(g_in[:, j], g_half[:, j]), 0.5 * whole, atol=1e-9)
        assert np.allclose(geodesic_angle(g_half[:, j], ori[:, s]), 0.5 * whole, atol=1e-9)
    assert sa.anchor(pose, ori, 0.0) is pose


def test_the_turn_is_smoothed_so_white_sensor_noise_is_damped():
    pose = np.repeat(_pose(1, seed=4), 200, axis=0)
    rng = np.random.default_rng(5)
    noise = rng.normal(0.0, np.radians(1.0), (200, 6, 3))
    glob, _ = forward_kinematics(pose)
    ori = glob[:, list(IMU_JOINTS)] @ axis_angle_to_matrix(noise)
    g_out, _ = forward_kinematics(sa.anchor(pose, ori, 1.0))
    for s, j in enumerate(IMU_JOINTS[:5]):
        passed = matrix_to_axis_angle(np.swapaxes(glob[:, j], -1, -2) @ g_out[:, j])
        # the anchored bone follows the noise only through the kernel: its frame-to-frame change is a
        # small part of the raw noise's
        assert np.diff(passed, axis=0).std() < 0.3 * np.diff(noise[:, s], axis=0).std(), j
        # and it is the kernel's weighted mean of the noise
        assert np.abs(passed - sa.smooth_over_time(noise[:, None, s])[:, 0]).max() < 1e-9


def test_smoothing_keeps_a_constant_and_a_ramp_inside():
    x = np.ones((30, 2, 3)) * 0.3
    assert np.allclose(sa.smooth_over_time(x), 0.3)
    ramp = np.arange(100.0)[:, None, None] * np.ones((1, 1, 3))
    sm = sa.smooth_over_time(ramp)
    assert np.allclose(sm[sa.RADIUS:-sa.RADIUS], ramp[sa.RADIUS:-sa.RADIUS])
    # the short-span (one product) and the long-span (shifted sums) forms are the same kernel
    long = np.random.default_rng(6).normal(size=(130, 5, 3))
    assert np.allclose(sa.smooth_over_time(long[:64])[:64 - sa.RADIUS], sa.smooth_over_time(long)[:64 - sa.RADIUS])


def test_online_windows_anchor_their_read_rows_as_a_whole_window_would():
    pose = _pose(2 * op.WINDOW, seed=7).reshape(2, op.WINDOW, 24, 3, 3)
    rng = np.random.default_rng(8)
    ori = np.stack([_measured(p, rng.normal(0.0, 0.1, (6, 3))) for p in pose])
    ori = ori @ axis_angle_to_matrix(rng.normal(0.0, 0.02, ori.shape[:-2] + (3,)))   # not constant in time
    whole = sa.anchor(pose, ori, 0.8)
    tail = sa.anchor_windows(pose, ori, 0.8)
    assert np.abs(tail[:, op.OUTPUT_INDEX:] - whole[:, op.OUTPUT_INDEX:]).max() < 1e-12
    assert np.abs(tail[:, :op.OUTPUT_INDEX] - pose[:, :op.OUTPUT_INDEX]).max() == 0.0


@pytest.mark.parametrize("strength,sigma", [(1.0, sa.CORRECTION_SIGMA), (0.6, 0.0)])
def test_a_long_take_is_anchored_as_the_short_form_anchors_it(monkeypatch, strength, sigma):
    """From sa.LONG frames on a take runs with time as the last axis; the figures are the short form's,
    wide turns (the log's quaternion route) and the kernel's renormalised ends included."""
    num = sa.LONG + 40
    pose = _pose(num, seed=11)
    rng = np.random.default_rng(12)
    ori = _measured(pose, rng.normal(0.0, 0.3, (6, 3)))
    ori = ori @ axis_angle_to_matrix(rng.normal(0.0, 0.05, ori.shape[:-2] + (3,)))
    ori[50:53, 2] = ori[50:53, 2] @ axis_angle_to_matrix(np.array([2.9, 0.0, 0.0]))   # past the closed form
    long = sa.anchor(pose.astype(np.float32), ori, strength, sigma)
    monkeypatch.setattr(sa, "LONG", 10 ** 9)
    short = sa.anchor(pose.astype(np.float32), ori, strength, sigma)
    assert long.dtype == np.float32 and np.abs(long - short).max() < 1e-6
    assert np.abs(long - pose).max() > 0.1


def test_log_and_exp_agree_with_the_quaternion_route_up_to_a_half_turn():
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_quat, quat_to_matrix
    rng = np.random.default_rng(9)
    axis = rng.normal(size=(500, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    aa = axis * rng.uniform(0.0, np.pi - 1e-3, (500, 1))
    aa[:3] = [[0, 0, 0], [1e-10, 0, 0], [0, 0, np.pi - 1e-6]]
    r = quat_to_matrix(axis_angle_to_quat(aa))
    assert np.abs(axis_angle_to_matrix(aa) - r).max() < 1e-9      # Rodrigues, as the anchoring applies it
    assert np.abs(sa._log(r) - matrix_to_axis_angle(r)).max() < 1e-6


@pytest.mark.parametrize("bad", [-0.1, 1.5, "strong", None, float("nan")])
def test_bad_strength_is_refused(bad):
    with pytest.raises(ValueError):
        sa.check_strength(bad)


# -- in the engine (the tiny model: random weights, so its sensor bones are far from its sensors) --------
from gaip_mocap.gaip_blender.engine import Engine  # noqa: E402
from onnx_fixture import random_take, tiny_model  # noqa: E402,F401 (tiny_model is a fixture)


def _bone_error(pose, ori):
    glob, _ = forward_kinematics(np.asarray(pose, np.float64))
    return np.degrees(geodesic_angle(glob[:, list(IMU_JOINTS[:5])], np.asarray(ori, np.float64)[:, :5])).mean()


def test_engine_offline_anchors_the_network_output(tiny_model):
    ori, acc = random_take(120, seed=11)
    raw = Engine(*tiny_model, smooth=0, anchor=0).solve(ori, acc)
    anchored = Engine(*tiny_model, smooth=0, anchor=1.0).solve(ori, acc)
    want = sa.anchor(raw.pose, ori.astype(np.float32), 1.0)
    assert np.abs(anchored.pose - want).max() < 1e-5
    assert _bone_error(anchored.pose, ori) < 0.5 * _bone_error(raw.pose, ori)
    # the joints handed out are the anchored pose's own
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    assert np.abs(anchored.joints - root_relative_joints(anchored.pose)).max() < 1e-4
    assert Engine(*tiny_model).anchor == sa.DEFAULT_STRENGTH
    with pytest.raises(ValueError, match="anchoring"):
        Engine(*tiny_model, anchor=2)


def test_live_stream_anchors_as_the_online_solve_does(tiny_model):
    """Default engine (blend, smoothing and anchoring on): every pose the stream hands out is the online
    solve's; and without blend and smoothing it is the window read at index 20, anchored alone."""
    ori, acc = random_take(60, seed=12)
    ori, acc = ori.astype(np.float32), acc.astype(np.float32)
    for eng in (Engine(*tiny_model), Engine(*tiny_model, online_blend=False, smooth=0, anchor=0.7)):
        whole = eng.solve(ori, acc, mode="online").pose
        stream, seen = eng.stream(), 0
        for t in range(len(ori)):
            pose = stream.push(ori[t], acc[t])
            if pose is not None:
                assert np.abs(pose - whole[stream.last_frame]).max() < 1e-5
                seen += 1
        assert seen == len(ori) - op.LATENCY
    for i in (0, 25, 59):
        idx = op.window_indices(i, len(ori))
        p, _ = eng.run_windows(ori[idx][None], acc[idx][None])
        want = sa.anchor(p, ori[idx][None], 0.7)[0, op.OUTPUT_INDEX]
        assert np.abs(whole[i] - want).max() < 1e-5, i

"""Output smoothing (gaip_blender.output_smoothing) and how the engine applies it, offline and online."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import online_protocol as op
from gaip_mocap.gaip_blender import output_smoothing as S
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.fk import forward_kinematics, root_relative_joints
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle, gram_schmidt
from gaip_mocap.mocap_data.metrics import jitter_of_positions
from onnx_fixture import random_take, tiny_model  # noqa: F401 (tiny_model is a fixture)

SIGMA = 1.5


def gauss(k, sigma=SIGMA):
    return np.exp(-0.5 * (k / sigma) ** 2)


def test_taps_reach_three_sigma_but_never_past_the_windows_future():
    assert S.taps(0) == (0, pytest.approx(np.ones(1)))
    r, w = S.taps(1.0)
    assert r == 3 and w[3] == 1.0 and w[0] == pytest.approx(np.exp(-4.5))
    r, w = S.taps(4.0)
    assert r == op.FUTURE and len(w) == 2 * op.FUTURE + 1
    for bad in (-1, float("nan"), float("inf"), "x"):
        with pytest.raises(ValueError):
            S.check_sigma(bad)


def test_offline_smoothing_is_the_centred_weighted_mean_with_odd_reflections_past_the_ends(tiny_model):
    ori, acc = random_take(50, seed=11)
    raw = Engine(*tiny_model, smooth=0, anchor=0).solve(ori, acc)
    sol = Engine(*tiny_model, smooth=SIGMA, anchor=0).solve(ori, acc)
    r, _ = S.taps(SIGMA)
    num = len(ori)
    x = raw.pose.astype(np.float64)

    def frame(u):  # past the ends: 2 x[0] - x[-u], 2 x[T-1] - x[2(T-1) - u]
        return 2 * x[0] - x[-u] if u < 0 else 2 * x[num - 1] - x[2 * (num - 1) - u] if u >= num else x[u]

    for t in (0, 1, 2, 25, num - 2, num - 1):
        w = np.array([gauss(k) for k in range(-r, r + 1)])
        pose = gram_schmidt(sum(wi * frame(t + k) for wi, k in zip(w, range(-r, r + 1))) / w.sum())
        assert np.abs(sol.pose[t] - pose).max() < 1e-5, t
        assert np.abs(sol.joints[t] - root_relative_joints(pose)).max() < 1e-5, t
    assert np.abs(sol.pose - raw.pose).max() > 1e-3           # it does something ...
    assert np.abs(sol.pose[[0, -1]] - raw.pose[[0, -1]]).max() < 1e-5  # ... but the ends stay where they are
    rtr = np.einsum("tjki,tjkl->tjil", sol.pose.astype(np.float64), sol.pose.astype(np.float64))
    assert np.abs(rtr - np.eye(3)).max() < 1e-5 and np.linalg.det(sol.pose).min() > 0.999


def _direct(eng, ori, acc, i):
    idx = op.window_indices(i, len(ori))
    return eng.run_windows(ori[idx][None].astype(np.float32), acc[idx][None].astype(np.float32))


def test_online_smoothing_uses_handed_out_past_and_the_newest_windows_future(tiny_model):
    """Frame t = GS(sum_k w_k x_k / sum_k w_k): x_k for k <= 0 is frame t + k as the unsmoothed engine
    hands it out (the blend), x_k for k > 0 is the window read at t at index 20 + k; the stream and the
    batched take (across batch boundaries) agree with it."""
    from gaip_mocap.gaip_blender import engine as engine_module

    eng = Engine(*tiny_model, smooth=SIGMA, anchor=0)
    num = 60
    ori, acc = random_take(num, seed=5)
    handed = Engine(*tiny_model, smooth=0, anchor=0).solve(ori, acc, mode="online")
    stream = eng.stream()
    streamed = [p for p in (stream.push(ori[t], acc[t]) for t in range(num)) if p is not None] + stream.flush()
    batch = engine_module.ONLINE_BATCH
    engine_module.ONLINE_BATCH = 16
    try:
        sol = eng.solve(ori, acc, mode="online")
    finally:
        engine_module.ONLINE_BATCH = batch
    r, _ = S.taps(SIGMA)
    for t in (0, 1, 4, 15, 16, 17, 31, num - 6, num - 1):
        p, j = _direct(eng, ori, acc, t)
        total, weight = np.zeros((24, 3, 3)), 0.0
        for k in range(-r, r + 1):
            if t + k < 0:
                continue
            w = gauss(k)
            total += w * (handed.pose[t + k] if k <= 0 else p[0, op.OUTPUT_INDEX + k])
            weight += w
        want = gram_schmidt(total / weight)
        assert np.abs(sol.pose[t] - want).max() < 1e-5, t
        assert np.abs(streamed[t] - want).max() < 1e-5, t
        assert np.abs(sol.joints[t] - root_relative_joints(want)).max() < 1e-5, t
    assert len(streamed) == num


@pytest.mark.parametrize("smooth", [0, SIGMA])
@pytest.mark.parametrize("blend", [False, True])
def test_the_joints_handed_out_are_always_the_keyed_poses_own(tiny_model, smooth, blend):
    """Whatever the setting, solve() and the stream hand out joints = forward kinematics of the pose they
    hand out (the graph's own joints output is that too, to float32)."""
    eng = Engine(*tiny_model, smooth=smooth, online_blend=blend)
    ori, acc = random_take(40, seed=9)
    for mode in ("offline", "online"):
        sol = eng.solve(ori, acc, mode=mode)
        assert np.abs(sol.joints - root_relative_joints(sol.pose)).max() < 1e-4, mode
    stream = eng.stream()
    for t in range(len(ori)):
        if stream.push(ori[t], acc[t]) is not None:
            _, pos = forward_kinematics(sol.pose[stream.last_frame].astype(np.float64))
            assert np.abs(stream.last_joints - (pos - pos[:1])).max() < 1e-4


def test_root_relative_joints_is_forward_kinematics_from_the_root():
    rng = np.random.default_rng(4)
    pose = axis_angle_to_matrix(rng.normal(size=(7, 24, 3)))
    _, pos = forward_kinematics(pose)
    assert np.abs(root_relative_joints(pose) - (pos - pos[:, :1])).max() < 1e-12
    assert np.abs(root_relative_joints(pose[3]) - (pos[3] - pos[3, :1])).max() < 1e-12


def test_a_linear_trend_is_kept_to_the_last_frame():
    x = np.linspace(0.0, 1.0, 40)[:, None] * np.array([[1.0, -2.0, 0.5]])
    assert np.abs(S.smooth_take({"joints": x}, 2.0)["joints"] - x).max() < 1e-6


def test_a_constant_pose_is_kept_and_frame_noise_is_cut():
    rng = np.random.default_rng(0)
    num = 300
    t = np.arange(num) / 60.0
    aa = np.zeros((num, 24, 3))
    aa[:, :, 0] = 0.6 * np.sin(2 * np.pi * 1.0 * t)[:, None]           # a 1 Hz swing on every joint
    clean = axis_angle_to_matrix(aa)
    noisy = axis_angle_to_matrix(aa + rng.normal(scale=np.radians(1.0), size=aa.shape))
    const = np.broadcast_to(clean[:1], clean.shape).copy()
    out = S.smooth_take({"pose": const}, SIGMA)["pose"]
    assert np.abs(out - const).max() < 1e-6
    smoothed = S.smooth_take({"pose": noisy, "joints": noisy[..., 0]}, SIGMA, rotations=("pose",))
    # the 1 Hz motion stays (within a small fraction of its 34 deg amplitude) ...
    assert np.degrees(geodesic_angle(S.smooth_take({"pose": clean}, SIGMA)["pose"][10:-10], clean[10:-10])).max() < 0.5
    # ... while the frame-to-frame noise's jitter drops by far more than half
    raw_j = jitter_of_positions(noisy[..., 0], 60.0)
    assert jitter_of_positions(smoothed["joints"], 60.0) < 0.2 * raw_j
    assert jitter_of_positions(smoothed["pose"][..., 0], 60.0) < 0.2 * raw_j


def test_sigma_zero_is_the_raw_output_and_the_default_is_on(tiny_model):
    ori, acc = random_take(40, seed=2)
    assert Engine(*tiny_model).smooth == S.DEFAULT_SIGMA > 0
    raw = Engine(*tiny_model, smooth=0, anchor=0, mirror=False)
    direct = raw.run_windows(ori[None].astype(np.float32), acc[None].astype(np.float32))[0][0]
    assert np.abs(raw.solve(ori, acc).pose - direct).max() < 1e-6
    assert np.abs(Engine(*tiny_model).solve(ori, acc).pose - direct).max() > 1e-3
    with pytest.raises(ValueError, match="sigma"):
        Engine(*tiny_model, smooth=-1)

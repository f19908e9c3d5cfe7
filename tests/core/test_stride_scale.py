"""gaip_blender.stride_scale: the shank sensors' zero-velocity update measures the stride of a synthetic
walk whose geometry is known, so a root that under-travels is stretched to the true path, and one that
over-travels is left alone; heights, the start, short steps and a take without gait cycles stay as they
were; the engine applies it offline only."""
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender import stride_scale as ss
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix

from edited_card import translation_with

FPS = 60.0
PERIOD = 75        # frames per gait cycle of one foot
SWING = 30         # frames of it in the air
STRIDE = 1.4       # metres an ankle moves per cycle


def _ankle_z(t, phase):
    """Ankle position along +z: still in stance, a cosine step of STRIDE in swing."""
    k, s = np.divmod(t + phase, PERIOD)
    step = np.clip((s - (PERIOD - SWING)) / SWING, 0.0, 1.0)
    return STRIDE * (k + 0.5 * (1.0 - np.cos(np.pi * step)))


def synthetic_walk(frames=480, bias=0.0, under=0.8, acc_n=1):
    """(trans, joints, contact, ori, acc, true root travel per frame): shanks pitching about their ankles,
    the sensor sites on the shanks, their free acceleration by second differences over acc_n frames; the
    take under-swings: its root and its ankles (root + root-relative joint) cover `under` of the true path,
    with each planted foot still."""
    t = np.arange(frames, dtype=np.float64)
    speed = STRIDE / PERIOD * FPS
    root = np.zeros((frames, 3))
    root[:, 2] = speed * t / FPS
    ori = np.tile(np.eye(3), (frames, 6, 1, 1))
    acc = np.zeros((frames, 6, 3))
    contact = np.zeros((frames, 2))
    joints = np.zeros((frames, 24, 3))
    for f, (sensor, ankle_joint) in enumerate(ss.LEGS):
        phase = 0 if f == 0 else PERIOD // 2
        ankle = np.zeros((frames, 3))
        ankle[:, 2] = _ankle_z(t, phase)
        pitch = 0.5 * np.sin(2 * np.pi * (t + phase) / PERIOD)
        rot = axis_angle_to_matrix(np.stack([pitch, 0 * pitch, 0 * pitch], axis=1))
        ori[:, sensor] = rot
        site = ankle - rot @ ss.SHINS[f]
        n = acc_n
        a = np.zeros_like(site)
        a[n:-n] = (site[:-2 * n] + site[2 * n:] - 2 * site[n:-n]) * FPS ** 2 / n ** 2
        a[:n], a[-n:] = a[n], a[-n - 1]
        acc[:, sensor] = a + bias
        contact[:, f] = ((t + phase) % PERIOD < PERIOD - SWING).astype(float)
        joints[:, ankle_joint] = under * (ankle - root)
    trans = under * root
    trans[:, 1] = 0.02 * np.sin(t / 7.0)                      # some height that must survive
    return trans, joints, contact, ori, acc, root[:, 2]


@pytest.mark.parametrize("bias", [0.0, 0.3])
def test_the_cycles_measure_the_true_stride_against_the_roots_travel(bias):
    """A constant acceleration bias (0.3 m/s^2) leaves the ratio alone: the update at both ends takes it out."""
    trans, joints, contact, ori, acc, _ = synthetic_walk(bias=bias)
    cycles = ss.take_cycles(trans, joints, contact, ori, acc, FPS)
    assert len(cycles) >= 8                                     # both feet, every cycle but the open ends
    np.testing.assert_allclose(cycles[:, 1], 1 / 0.8, rtol=0.02)


@pytest.mark.parametrize("strength", [1.0, 0.5])
def test_the_root_is_stretched_to_the_path_the_feet_walked(strength):
    trans, joints, contact, ori, acc, true_z = synthetic_walk()
    out = ss.take_translation(trans, joints, contact, ori, acc, FPS, strength)
    want = 0.8 * (1 + strength * (1 / 0.8 - 1))                 # the share of the true speed
    mid = slice(PERIOD, len(trans) - PERIOD)                     # where cycles lie on both sides
    speed = np.diff(out[mid, 2]) * FPS
    np.testing.assert_allclose(speed, want * np.diff(true_z[mid]).mean() * FPS, rtol=0.03)
    assert np.array_equal(out[:, 1], trans[:, 1]) and np.array_equal(out[0], trans[0])
    assert np.abs(out[:, 0]).max() == 0                          # no sideways travel made up


def test_a_longer_horizon_bridges_a_span_without_cycles():
    """No stance from frame 200 to 400 (no cycle there): the frames in the middle of that span are further
    than HORIZON_S from every cycle and keep the fused steps; a 3 s horizon reaches the cycles either side."""
    trans, joints, contact, ori, acc, true_z = synthetic_walk(frames=600)
    contact[200:400] = 0.0
    mids = ss.take_cycles(trans, joints, contact, ori, acc, FPS)[:, 0]
    gap = slice(290, 310)
    assert np.abs(mids[:, None] - np.arange(290, 310)).min() > ss.HORIZON_S * FPS
    near = ss.take_translation(trans, joints, contact, ori, acc, FPS, 1.0)
    far = ss.take_translation(trans, joints, contact, ori, acc, FPS, 1.0, horizon_s=3.0)
    np.testing.assert_allclose(np.diff(near[gap, 2]), np.diff(trans[gap, 2]))
    np.testing.assert_allclose(np.diff(far[gap, 2]), np.diff(true_z[gap]), rtol=0.03)
    with pytest.raises(ValueError, match="horizon"):
        ss.take_translation(trans, joints, contact, ori, acc, FPS, 1.0, horizon_s=0)


def test_the_scaling_only_lengthens():
    """The update under-measures real strides, so a take that travels further than it says is not shortened."""
    trans, joints, contact, ori, acc, _ = synthetic_walk(under=1.25)
    cycles = ss.take_cycles(trans, joints, contact, ori, acc, FPS)
    assert len(cycles) >= 8 and np.all(cycles[:, 1] == 1.0)         # 0.8 measured, clipped to 1
    assert np.allclose(ss.take_translation(trans, joints, contact, ori, acc, FPS, 1.0), trans)


def test_the_gain_multiplies_the_measured_stride():
    trans, joints, contact, ori, acc, _ = synthetic_walk(under=0.9)
    plain = ss.take_cycles(trans, joints, contact, ori, acc, FPS)
    more = ss.take_cycles(trans, joints, contact, ori, acc, FPS, gain=1.1)
    np.testing.assert_allclose(plain[:, 1], 1 / 0.9, rtol=0.02)
    np.testing.assert_allclose(more[:, 1], 1.1 * plain[:, 1])
    over = synthetic_walk(under=1.05)                              # measured 1/1.05: the gain lifts it over 1
    np.testing.assert_allclose(ss.take_cycles(*over[:5], FPS, gain=1.1)[:, 1], 1.1 / 1.05, rtol=0.02)
    with pytest.raises(ValueError, match="gain"):
        ss.take_translation(trans, joints, contact, ori, acc, FPS, 1.0, gain=0.5)


def _slide(acc, foot, at, size=2.0, frames=15):
    """acc with the foot's sensor pushed forward for `frames` frames from frame `at`: what a foot that is not
    still at the next mid-stance (a slide, a pivot) looks like to the update, which then no longer closes."""
    sensor = ss.LEGS[foot][0]
    out = acc.copy()
    out[at:at + frames, sensor, 2] += size
    return out


def test_a_cycle_whose_update_does_not_close_is_left_out():
    """A push of 2 m/s^2 for a quarter second inside one cycle leaves the update 0.5 m/s short at its end: the
    gate drops that cycle (and only that one) and the ratios left are the clean ones."""
    trans, joints, contact, ori, acc, _ = synthetic_walk()
    mids = ss.mid_stances(contact[:, 0])
    bad = _slide(acc, 0, mids[2] + 10)
    clean = ss.take_cycles(trans, joints, contact, ori, acc, FPS, max_miss=0.3)
    kept = ss.take_cycles(trans, joints, contact, ori, bad, FPS, max_miss=0.3)
    loose = ss.take_cycles(trans, joints, contact, ori, bad, FPS)
    assert len(loose) == len(clean) and len(kept) == len(clean) - 1
    assert np.abs(loose[:, 1] - 1 / 0.8).max() > 0.05                  # ungated, the push bends one ratio
    np.testing.assert_allclose(kept[:, 1], 1 / 0.8, rtol=0.02)
    with pytest.raises(ValueError, match="max_miss"):
        ss.check_max_miss(0.0)


def test_the_turn_rate_stands_orientation_noise():
    """1 degree of white noise on the shank sensors' orientation: central differences at the ZUPT points turn it
    into stride error, the slope over +-RATE_HALF frames does not."""
    trans, joints, contact, ori, acc, _ = synthetic_walk(frames=900)
    rng = np.random.default_rng(3)
    noisy = ori.copy()
    for sensor, _ in ss.LEGS:
        noisy[:, sensor] = axis_angle_to_matrix(rng.normal(0, np.radians(1.0), (len(ori), 3))) @ ori[:, sensor]

    def spread(half):
        real = ss.RATE_HALF
        ss.RATE_HALF = half
        try:
            r = ss.take_cycles(trans, joints, contact, noisy, acc, FPS)[:, 1]
        finally:
            ss.RATE_HALF = real
        return np.abs(r - 1 / 0.8).mean()

    assert ss.RATE_HALF > 1
    assert spread(ss.RATE_HALF) < 0.5 * spread(1) and spread(ss.RATE_HALF) < 0.03


def test_steps_shorter_than_a_stride_do_not_count(monkeypatch):
    trans, joints, contact, ori, acc, _ = synthetic_walk()
    assert len(ss.take_cycles(trans, joints, contact, ori, acc, FPS)) >= 8
    monkeypatch.setattr(ss, "MIN_TRAVEL_M", 0.8 * STRIDE + 0.01)   # the take's ankles cover 0.8 of a stride
    assert len(ss.take_cycles(trans, joints, contact, ori, acc, FPS)) == 0


def test_without_gait_cycles_or_at_strength_zero_the_root_is_unchanged():
    trans, joints, contact, ori, acc, _ = synthetic_walk()
    assert np.array_equal(ss.take_translation(trans, joints, contact, ori, acc, FPS, 0.0), trans)
    standing = np.ones_like(contact)                            # one endless stance: no cycle
    assert np.array_equal(ss.take_translation(trans, joints, standing, ori, acc, FPS, 1.0), trans)
    still = np.zeros_like(trans)                                # the take's ankles do not travel: no ratio
    assert len(ss.take_cycles(still, np.zeros_like(joints), contact, ori, acc, FPS)) == 0


def test_mid_stances_merge_short_gaps_and_drop_short_stances():
    p = np.zeros(100)
    p[10:30] = 0.9
    p[33:40] = 0.9                                              # a 3-frame flicker up: one stance 10..39
    p[60:62] = 0.9                                              # too short to count
    p[80:90] = 0.9
    p[90:95] = 0.5                                              # hysteresis: still down above 0.4
    assert ss.mid_stances(p) == [24, 87]


@pytest.mark.parametrize("bad", [-0.1, 1.5, "x", None])
def test_bad_strengths_are_refused(bad):
    with pytest.raises(ValueError, match="stride scaling strength"):
        ss.check_strength(bad)


WALK = Path(__file__).resolve().parents[1] / "fixtures" / "takes" / "cmu07_05_walk.gtake"
SHIPPED = Path(__file__).resolve().parents[2] / "models" / "gaip.onnx"


def _walk():
    from gaip_mocap.gaip_blender.importers import load_imu_file
    rec = load_imu_file(WALK)
    return rec.require_calibrated().astype(np.float32), rec.acc.astype(np.float32)


def test_the_engine_scales_the_offline_root_before_the_lock_and_leaves_online_alone():
    """On the walking fixture with the shipped pair: a card strength makes the offline root the fusion's
    root through take_translation (with the keyed pose's joints), the foot lock then plants that root;
    online solves do not change unless the card sets zupt_online (test_stride_stream)."""
    from gaip_mocap.gaip_blender import foot_lock
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    ori, acc = _walk()
    plain, scaled = Engine(SHIPPED, foot_lock=False), Engine(SHIPPED)
    plain.translation.zupt_strength = 0.0
    scaled.translation.zupt_strength = 1.0
    for e in (plain, scaled):       # the root smoothing after it has its own test (test_translation_joints_sigma)
        e.translation.root_sigma = 0.0
    base = plain.solve(ori, acc)
    sol = scaled.solve(ori, acc)
    tm = scaled.translation
    want = ss.take_translation(base.trans, root_relative_joints(base.pose), base.contact, ori, acc, plain.fps, 1.0,
                               tm.zupt_gain, tm.zupt_max_miss, tm.zupt_horizon_s)
    assert np.abs(want - base.trans).max() > 0.01                 # the walk has cycles: the root moves on
    np.testing.assert_allclose(sol.trans, want, atol=1e-9)
    np.testing.assert_allclose(sol.pose, foot_lock.lock_take(base.pose, want, base.contact), atol=1e-6)
    plain.foot_lock = True
    scaled.translation.zupt_online = False
    on_plain, on_scaled = plain.solve(ori, acc, mode="online"), scaled.solve(ori, acc, mode="online")
    assert np.array_equal(on_plain.trans, on_scaled.trans)


@pytest.mark.parametrize("key,value", [("zupt_strength", 1.5), ("zupt_strength", -1), ("zupt_strength", "strong"),
                                       ("zupt_gain", 0.9), ("zupt_gain", 2.0), ("zupt_gain", "x"),
                                       ("zupt_max_miss", 0), ("zupt_max_miss", -0.5), ("zupt_max_miss", "wide"),
                                       ("zupt_horizon_s", 0), ("zupt_horizon_s", -1), ("zupt_horizon_s", 31),
                                       ("zupt_horizon_s", "long")])
def test_a_bad_card_setting_is_refused(tmp_path, key, value):
    from gaip_mocap.gaip_blender.errors import ModelError
    from gaip_mocap.gaip_blender.translation import TranslationModel
    with pytest.raises(ModelError, match=key):
        TranslationModel(translation_with(tmp_path / "m", **{key: value}))


def test_a_card_without_gain_or_gate_measures_as_before(tmp_path):
    from gaip_mocap.gaip_blender.translation import TranslationModel
    model = TranslationModel(translation_with(tmp_path / "m", drop=("zupt_gain", "zupt_max_miss", "zupt_horizon_s")))
    assert model.zupt_gain == 1.0 and model.zupt_max_miss is None and model.zupt_horizon_s == ss.HORIZON_S

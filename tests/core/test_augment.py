"""On-the-fly augmentation of training windows (models/augment.py): each effect changes the window the
way it should, a window with no effect is the cache's slice, the draws are reproducible, and a tiny
training run with every augmentation trains and resumes to the same weights."""
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.gaip_blender.errors import InputError  # noqa: E402
from gaip_mocap.gaip_blender.rotations import geodesic_angle  # noqa: E402
from gaip_mocap.mocap_data.corpus import clip_arrays  # noqa: E402
from gaip_mocap.models.augment import Augment, augmented_window, window_rng  # noqa: E402
from gaip_mocap.models.data import WindowSampler, prepare, synthetic_clip  # noqa: E402
from gaip_mocap.models.train import main  # noqa: E402

ALL = {"realism": "light", "time_warp": [0.8, 1.25], "body_scale": 0.1, "p": 1.0}
NONE = {"speed": 1.0, "scale": None, "trans_scale": 1.0, "realism_seed": None}
W = 96


@pytest.fixture(scope="module")
def clip():
    """A clip exactly as the corpus cache stores one (mocap_data.corpus.clip_arrays), prepared."""
    s = synthetic_clip(480, np.random.default_rng(2))
    motion = SimpleNamespace(local_rots=s["pose"].astype(np.float64), trans=s["trans"].astype(np.float64), fps=60.0)
    return prepare(clip_arrays(motion))


def _aug(**kw):
    return Augment.from_config({**ALL, **kw})


def _interp(a, u):
    flat = a.reshape(len(a), -1)
    return np.stack([np.interp(u, np.arange(len(a)), flat[:, i]) for i in range(flat.shape[1])], -1).reshape(
        (len(u),) + a.shape[1:])


def test_rebuilt_window_without_change_is_the_cache_slice(clip):
    # body factors of exactly 1 force the rebuild (FK + imu_synth) and must give the cached window back
    w, _ = augmented_window(clip, 150, W, _aug(), None, dict(NONE, scale=np.ones(24)))
    for k in ("ori", "acc", "rel_rot", "rel_pos"):
        np.testing.assert_allclose(w[k], clip[k][150:150 + W], atol=1e-4, err_msg=k)
    plain, choice = augmented_window(clip, 150, W, _aug(), None, dict(NONE))
    assert all(np.array_equal(plain[k], clip[k][150:150 + W]) for k in plain)


@pytest.mark.parametrize("speed", [0.8, 1.25])
def test_time_warp_scales_acceleration_by_speed_squared(clip, speed):
    w, info = augmented_window(clip, 150, W, _aug(), None, dict(NONE, speed=speed))
    u = info["source_frames"]
    assert info["speed"] == speed and np.allclose(np.diff(u), speed)
    ref = _interp(clip["acc"], u)                        # the unwarped acceleration at the same instants
    ratio = np.linalg.norm(w["acc"], axis=-1).mean() / np.linalg.norm(ref, axis=-1).mean()
    assert ratio == pytest.approx(speed ** 2, rel=0.1), ratio
    assert abs(ratio - 1.0) > 0.25                       # clearly not the unwarped window
    # the pose follows the warped clock: the targets are the source's at the same instants
    pos = _interp(clip["rel_pos"], u)
    assert np.abs(w["rel_pos"] - pos).max() < 0.02


def test_body_scale_moves_sites_not_rotations(clip):
    factor = np.full(24, 1.1)
    w, _ = augmented_window(clip, 150, W, _aug(), None, dict(NONE, scale=factor, trans_scale=1.1))
    sl = slice(150, 150 + W)
    np.testing.assert_allclose(w["rel_rot"], clip["rel_rot"][sl], atol=1e-5)      # rotations unchanged
    assert np.degrees(geodesic_angle(w["ori"], clip["ori"][sl])).max() < 1e-3
    np.testing.assert_allclose(w["rel_pos"], 1.1 * clip["rel_pos"][sl], atol=1e-4)  # bones 10 % longer
    # sites along the bones (forearms, lower legs) and the pelvis move with them; the head's site is a
    # fixed offset above the head joint (imu_kinematics), so it scales only roughly
    body = [0, 1, 2, 3, 5]
    np.testing.assert_allclose(w["acc"][:, body], 1.1 * clip["acc"][sl][:, body], rtol=1e-3, atol=1e-3)
    head = np.linalg.norm(w["acc"][:, 4], axis=-1).mean() / np.linalg.norm(clip["acc"][sl][:, 4], axis=-1).mean()
    assert 1.02 < head < 1.1
    # drawn factors stay in range: global [0.9, 1.1] x part [0.95, 1.05]
    aug = _aug(p_realism=0.0, p_time_warp=0.0)
    for i in range(20):
        ch = aug.draw(window_rng(0, 0, i))
        assert ch["scale"] is not None and np.all((ch["scale"] > 0.855) & (ch["scale"] < 1.155))
        assert ch["speed"] == 1.0 and ch["realism_seed"] is None


def test_realism_changes_sensors_only_and_is_reproducible(clip):
    aug = _aug(p_time_warp=0.0, p_body_scale=0.0)
    a, ca = augmented_window(clip, 150, W, aug, window_rng(3, 1, 5))
    b, cb = augmented_window(clip, 150, W, aug, window_rng(3, 1, 5))
    c, _ = augmented_window(clip, 150, W, aug, window_rng(3, 1, 6))
    sl = slice(150, 150 + W)
    assert ca["realism_seed"] is not None and ca["realism_seed"] == cb["realism_seed"]
    assert all(np.array_equal(a[k], b[k]) for k in a)                   # same seed: same window
    assert not np.array_equal(a["acc"], c["acc"])                        # another window: other noise
    np.testing.assert_allclose(a["rel_rot"], clip["rel_rot"][sl], atol=1e-5)   # targets untouched
    assert np.degrees(geodesic_angle(a["ori"], clip["ori"][sl])).mean() > 0.5  # sensors are not
    assert np.abs(a["acc"] - clip["acc"][sl]).mean() > 0.01


def test_effects_are_independent_and_probability_holds():
    aug = _aug(p=0.5)
    draws = [aug.draw(window_rng(0, 0, i)) for i in range(400)]
    assert 0.4 < np.mean([d["speed"] != 1.0 for d in draws]) < 0.6
    assert 0.4 < np.mean([d["scale"] is not None for d in draws]) < 0.6
    speeds = [d["speed"] for d in draws if d["speed"] != 1.0]
    assert 0.8 <= min(speeds) and max(speeds) <= 1.25
    # switching realism off leaves the other effects' draws as they were
    off = _aug(p=0.5, realism="none")
    for i in range(50):
        d0, d1 = aug.draw(window_rng(0, 0, i)), off.draw(window_rng(0, 0, i))
        assert d0["speed"] == d1["speed"] and d1["realism_seed"] is None


def test_config_validation():
    assert Augment.from_config(None) is None and Augment.from_config({}) is None
    assert Augment.from_config({"p": 0.5}) is None                          # nothing switched on
    for bad in ({"mirror": True}, {"time_warp": [1.2, 0.9]}, {"body_scale": 0.7}, {"p": 2},
                {"realism": "loud"}):
        with pytest.raises(InputError):
            Augment.from_config({"realism": "light", **bad})


def test_sampler_windows_are_reproducible_across_a_resume():
    clips = [prepare(c) for c in (synthetic_clip(200, np.random.default_rng(i)) for i in range(2))]
    aug = _aug(p=0.5)
    a = WindowSampler(clips, 48, 24, 3, 9, augment=aug)
    first = [a.next() for _ in range(4)]
    b = WindowSampler(clips, 48, 24, 3, 9, augment=aug)
    b.next()
    b.next()
    c = WindowSampler(clips, 48, 24, 3, 9, augment=aug)
    c.load_state(b.state())
    n2, n3 = c.next(), c.next()
    for k in first[2]:
        assert torch.equal(first[2][k], n2[k]) and torch.equal(first[3][k], n3[k]), k
    plain = WindowSampler(clips, 48, 24, 3, 9).next()
    assert any(not torch.equal(plain[k], first[0][k]) for k in plain)    # augmentation did something


def test_sampler_workers_build_the_same_batches():
    """data.workers: forked processes build the augmented windows, a batch ahead; each window's effects
    depend on its position alone, so the batches are the ones one process builds, across epochs and a
    resume."""
    clips = [prepare(c) for c in (synthetic_clip(200, np.random.default_rng(i)) for i in range(2))]
    aug = _aug(p=0.7)
    one = WindowSampler(clips, 48, 24, 3, 9, augment=aug)
    many = WindowSampler(clips, 48, 24, 3, 9, augment=aug, workers=2)
    try:
        for _ in range(6):                           # 16 windows, 3 a batch: past an epoch's end
            a, b = one.next(), many.next()
            assert all(torch.equal(a[k], b[k]) for k in a)
            assert many.state() == one.state()       # the batch built ahead is not counted as taken
        resumed = WindowSampler(clips, 48, 24, 3, 9, augment=aug, workers=2)
        resumed.load_state(many.state())
        a, b = one.next(), resumed.next()
        assert all(torch.equal(a[k], b[k]) for k in a) and one.epoch == resumed.epoch == 1
        resumed.close()
    finally:
        many.close()
    assert many._pool is None


AUG_SET = ["--set", "augment.realism=light", "--set", "augment.time_warp=[0.8,1.25]",
           "--set", "augment.body_scale=0.1", "--set", "augment.p=0.5"]


def test_tiny_training_with_every_augmentation_trains_and_resumes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    base = ["--config", "models/configs/tiny.json", "--synthetic", "3", *AUG_SET]
    assert main([*base, "--out", str(a)]) == 0
    assert main([*base, "--out", str(b), "--steps", "9"]) == 0
    assert main([*base, "--out", str(b)]) == 0
    wa = torch.load(a / "last.pt", weights_only=False)
    wb = torch.load(b / "last.pt", weights_only=False)
    assert wa["step"] == wb["step"] == 14 and wa["cfg"]["augment"]["body_scale"] == 0.1
    assert all(torch.isfinite(v).all() for v in wa["model"].values())
    for k in wa["model"]:
        assert torch.equal(wa["model"][k], wb["model"][k]), k
    losses = [float(r.split(",")[6]) for r in (a / "train.csv").read_text().splitlines()[1:] if r.split(",")[6]]
    assert losses and all(np.isfinite(losses))


def test_calibration_residual_is_what_the_synthesised_calibration_session_leaves():
    """The closed form the augmentation applies equals the project's calibration run on a synthesised
    session (mocap_data.calibration_synth: imperfect T-pose and hold, sensors strapped 10-20 degrees off)."""
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from gaip_mocap.mocap_data import calibration_synth as cs
    from gaip_mocap.mocap_data.imu_realism import Realism
    from gaip_mocap.mocap_data.imu_synth import synthesize_from_fk
    from gaip_mocap.models.augment import apply_calibration_residual, calibration_residual
    s = synthetic_clip(240, np.random.default_rng(5))
    local, trans = s["pose"].astype(np.float64), s["trans"].astype(np.float64)
    session = cs.Session(tpose_deg=4.0, hold_deg=3.0)
    ori, acc, report = cs.calibrated_take(local, trans, 60.0, Realism(mount_min_deg=10, mount_max_deg=20), seed=3,
                                          session=session)
    assert report["uncorrected_mean_deg"] > 9 and report["mean_deg"] > 1   # mounted off, calibrated imperfectly
    rng = np.random.default_rng([3, 1])          # the session's own draws, in its order
    tpose = cs.random_turns(rng, session.tpose_deg, 24)
    hold = cs.random_turns(rng, session.hold_deg, 1)[0]
    from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS
    glob, pos = forward_kinematics(local, trans)
    clean_ori, clean_acc = synthesize_from_fk(glob, pos, 60.0)
    want_ori, want_acc = apply_calibration_residual(clean_ori, clean_acc, (hold, forward_kinematics(tpose)[0][list(IMU_JOINTS)]))
    assert np.degrees(geodesic_angle(ori, want_ori)).max() < 0.05
    assert np.abs(acc - want_acc)[5:-5].max() < 0.05 * np.abs(clean_acc).max()
    # and the drawn residual has the session's size: a turn of exactly hold_deg, bones off by the chain's sum
    e, t = calibration_residual(np.random.default_rng(0), 3.0, 2.0)
    assert np.degrees(geodesic_angle(e, np.eye(3))) == pytest.approx(2.0, abs=1e-6)
    assert 2.0 < np.degrees(geodesic_angle(t, np.eye(3))).mean() < 15.0


def test_calibration_residual_changes_sensors_only_and_leaves_the_other_draws_alone(clip):
    base = _aug(p=0.5)
    aug = Augment.from_config({**ALL, "p": 0.5, "calib_tpose_deg": 3, "calib_hold_deg": 2, "p_calib": 0.5})
    draws = [aug.draw(window_rng(0, 0, i)) for i in range(300)]
    assert 0.4 < np.mean([d["calib"] is not None for d in draws]) < 0.6
    for i in range(50):
        d0, d1 = base.draw(window_rng(0, 0, i)), aug.draw(window_rng(0, 0, i))
        assert d0["speed"] == d1["speed"] and d0["realism_seed"] == d1["realism_seed"]
    only = {**NONE, "calib": draws[[d["calib"] is not None for d in draws].index(True)]["calib"]}
    a, _ = augmented_window(clip, 40, W, aug, None, only)
    sl = slice(40, 40 + W)
    assert np.array_equal(a["rel_rot"], clip["rel_rot"][sl]) and np.array_equal(a["rel_pos"], clip["rel_pos"][sl])
    assert np.degrees(geodesic_angle(a["ori"], clip["ori"][sl])).mean() > 1.0
    e, t = only["calib"]
    right = np.swapaxes(clip["ori"][sl], -1, -2) @ (e @ a["ori"] @ e.T)   # B^T (E ori' E^T) = T^T on every frame
    assert np.abs(right - np.swapaxes(t, -1, -2)[None]).max() < 1e-4
    for bad in ({"calib_tpose_deg": -1}, {"calib_hold_deg": 90}, {"p_calib": 1.5}):
        with pytest.raises(InputError):
            Augment.from_config({**ALL, **bad})

"""fusion.joints_sigma of the translation card: the engine smooths the pose graph's joints along time
before the translation graph reads them (each window on its own), so a live stream still equals the
online solve; a take's trend passes unchanged, jitter does not; bad values are refused."""
import json
import shutil

import numpy as np
import pytest

from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.errors import ModelError
from gaip_mocap.gaip_blender.output_smoothing import smooth_along_time
from gaip_mocap.gaip_blender.translation import TranslationModel

from onnx_fixture import random_take, tiny_model, tiny_pair  # noqa: F401

pytest.importorskip("torch")


def _card_with(folder, tiny_pair, sigma):  # noqa: F811
    shutil.copytree(tiny_pair[0].parent, folder)
    card = folder / "translation.json"
    data = json.loads(card.read_text())
    data.setdefault("fusion", {})["joints_sigma"] = sigma
    card.write_text(json.dumps(data))
    return folder


def test_the_graph_reads_the_smoothed_joints(tiny_pair, tmp_path):  # noqa: F811
    model = TranslationModel(_card_with(tmp_path / "m", tiny_pair, 2.0) / "translation.onnx")
    assert model.joints_sigma == 2.0
    rng = np.random.default_rng(0)
    ori, acc = (x.astype(np.float32)[None] for x in random_take(40, 1))
    trend = np.linspace(0.0, 1.0, 40)[None, :, None, None] * np.ones((1, 40, 24, 3))
    joints = (trend + rng.normal(scale=0.02, size=trend.shape)).astype(np.float32)
    got = model.run(ori, acc, joints)
    smoothed = np.moveaxis(smooth_along_time(np.moveaxis(joints, 1, 0), 2.0), 0, 1)
    want = model.session.run(["contact", "velocity"], {"ori": ori, "acc": acc, "joints": smoothed})
    raw = model.session.run(["contact", "velocity"], {"ori": ori, "acc": acc, "joints": joints})
    for g, w, r in zip(got, want, raw):
        np.testing.assert_allclose(g, w, atol=1e-6)
        assert np.abs(g - r).max() > 1e-6                       # the smoothing reached the graph
    jitter = np.abs(np.diff(smoothed - trend, axis=1)).mean() / np.abs(np.diff(joints - trend, axis=1)).mean()
    assert jitter < 0.3                                          # the frame-to-frame shake is mostly gone
    np.testing.assert_allclose(smooth_along_time(trend[0], 2.0), trend[0], atol=1e-6)   # a trend is kept


def test_a_card_without_it_feeds_the_joints_as_they_are(tiny_pair):  # noqa: F811
    model = TranslationModel(tiny_pair[0].parent / "translation.onnx")
    assert model.joints_sigma == 0.0


def test_the_live_stream_still_equals_the_online_solve(tiny_pair, tmp_path):  # noqa: F811
    folder = _card_with(tmp_path / "m", tiny_pair, 2.0)
    engine, plain = Engine(folder / "pose.onnx"), Engine(*tiny_pair[:2])
    assert engine.translation.joints_sigma == 2.0
    ori, acc = (x.astype(np.float32) for x in random_take(80, 4))
    whole = engine.solve(ori, acc, mode="online")
    stream, live = engine.stream(), []
    for t in range(len(ori)):
        if stream.push(ori[t], acc[t]) is not None:
            live.append(stream.last_trans)
    stream.flush()
    live += stream.flushed_trans
    np.testing.assert_allclose(np.array(live), whole.trans, atol=1e-5)
    assert np.abs(whole.contact - plain.solve(ori, acc, mode="online").contact).max() > 1e-6


@pytest.mark.parametrize("sigma", [-1, 5.5, "x"])
def test_bad_values_are_refused(tiny_pair, tmp_path, sigma):  # noqa: F811
    with pytest.raises(ModelError, match="joints_sigma"):
        TranslationModel(_card_with(tmp_path / "m", tiny_pair, sigma) / "translation.onnx")


def test_with_noisy_orientations_the_shipped_card_keeps_finding_the_ground():
    """The real walk fixture and the shipped pair: 1 degree of white orientation noise (what a real sensor
    has) makes the unsmoothed contact head lose most stances; with the card's joints_sigma it finds them as
    well as on the clean take."""
    from pathlib import Path

    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from gaip_mocap.gaip_blender.importers import load_imu_file
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    from gaip_mocap.mocap_data.translation_metrics import foot_contacts
    root = Path(__file__).resolve().parents[2]
    rec = load_imu_file(root / "tests" / "fixtures" / "takes" / "cmu07_05_walk.gtake")
    ori, acc = rec.require_calibrated().astype(np.float32), rec.acc.astype(np.float32)
    shake = axis_angle_to_matrix(np.random.default_rng(0).normal(0.0, np.radians(1.0), size=ori.shape[:2] + (3,)))
    noisy = (ori @ shake).astype(np.float32)
    truth = foot_contacts(forward_kinematics(rec.gt_pose, rec.gt_trans)[1], rec.fps)
    engine = Engine(root / "models" / "gaip.onnx")
    assert engine.translation.joints_sigma > 0
    smoothed = engine.solve(noisy, acc).contact[truth].mean()
    clean = engine.solve(ori, acc).contact[truth].mean()
    engine.translation.joints_sigma = 0.0
    unsmoothed = engine.solve(noisy, acc).contact[truth].mean()
    assert truth.mean() > 0.3 and unsmoothed < 0.7 < clean - 0.1
    assert smoothed > clean - 0.05


def test_a_short_window_is_smoothed_by_the_same_map_as_a_take():
    from gaip_mocap.gaip_blender import output_smoothing as osm
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 24, 3)).astype(np.float32)
    r, w = osm.taps(1.5)
    blocks = np.empty_like(x)
    for lo, hi, total in osm._smoothed_blocks(x, r, (w / w.sum()).astype(np.float32)):
        blocks[lo:hi] = total
    short = osm.smooth_along_time(x, 1.5)                      # 40 <= SHORT: the matrix product
    np.testing.assert_allclose(short, blocks, atol=2e-6)
    assert np.abs(short - x).max() > 0.1
    long = osm.smooth_along_time(np.concatenate([x] * 3), 1.5)  # the block path
    np.testing.assert_allclose(long[50:70], osm.smooth_along_time(np.concatenate([x] * 3)[45:75], 1.5)[5:25], atol=2e-6)


def test_an_offline_solve_smooths_the_root_before_the_lock_and_online_keeps_it():
    """fusion.root_sigma on the real walk fixture with the shipped pair: the offline root is the fused root
    smoothed (float64), the lock then plants that root; an online solve is left as fused."""
    from pathlib import Path

    from gaip_mocap.gaip_blender import foot_lock
    from gaip_mocap.gaip_blender.importers import load_imu_file
    root = Path(__file__).resolve().parents[2]
    rec = load_imu_file(root / "tests" / "fixtures" / "takes" / "cmu07_05_walk.gtake")
    ori, acc = rec.require_calibrated().astype(np.float32), rec.acc.astype(np.float32)
    shipped = root / "models" / "gaip.onnx"
    plain, smoothed = Engine(shipped, foot_lock=False), Engine(shipped)
    assert smoothed.translation.root_sigma > 0
    plain.translation.root_sigma = 0.0
    base, sol = plain.solve(ori, acc), smoothed.solve(ori, acc)
    want = smooth_along_time(base.trans, smoothed.translation.root_sigma, np.float64)
    assert sol.trans.dtype == np.float64
    np.testing.assert_allclose(sol.trans, want, atol=1e-12)
    np.testing.assert_allclose(sol.pose, foot_lock.lock_take(base.pose, want, base.contact), atol=1e-6)
    rough = lambda t: np.abs(np.diff(t, 2, axis=0)).mean()     # noqa: E731
    assert rough(sol.trans) < 0.8 * rough(base.trans)
    assert np.abs(sol.trans[-1] - base.trans[-1]).max() < 0.01      # the path itself is kept
    plain.foot_lock = True
    np.testing.assert_array_equal(plain.solve(ori, acc, mode="online").trans, smoothed.solve(ori, acc, mode="online").trans)


@pytest.mark.parametrize("sigma", [-0.5, 6])
def test_a_bad_root_sigma_is_refused(tiny_pair, tmp_path, sigma):  # noqa: F811
    folder = tmp_path / "m"
    shutil.copytree(tiny_pair[0].parent, folder)
    card = folder / "translation.json"
    data = json.loads(card.read_text())
    data.setdefault("fusion", {})["root_sigma"] = sigma
    card.write_text(json.dumps(data))
    with pytest.raises(ModelError, match="root_sigma"):
        TranslationModel(folder / "translation.onnx")


def test_the_sweeps_choose_by_their_rules():
    from gaip_mocap.devtools import contact_sweep, root_sweep
    rows = [(0.0, (0.9, 0.8), (0.4, 0.1)), (1.0, (0.9, 0.8), (0.88, 0.79)), (1.5, (0.9, 0.8), (0.91, 0.81)),
            (2.0, (0.92, 0.83), (0.92, 0.83))]
    assert contact_sweep.choose(rows) == (1.5, True)
    assert contact_sweep.choose(rows[:2]) == (1.0, False)
    assert root_sweep.choose({0.0: (12.0,), 1.0: (8.0,), 1.5: (7.0,), 2.0: (6.4,)}, 6.7) == 1.5
    assert root_sweep.choose({0.0: (6.0,), 1.0: (5.0,)}, 6.7) == 0.0
    assert abs(root_sweep.root_rms(np.stack([np.arange(10.0) ** 2 / 2, np.zeros(10), np.zeros(10)], -1), 1.0) - 1.0) < 1e-12

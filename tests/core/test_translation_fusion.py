"""models.translation_fusion: the foot_weight grid scores the feet the foot lock keys when asked, with
the lock's angle cost, and the choice honours both bounds."""
import numpy as np
import pytest

pytest.importorskip("torch")

from gaip_mocap.gaip_blender.engine import Engine  # noqa: E402
from gaip_mocap.models import translation_fusion as TF  # noqa: E402
from gaip_mocap.models.data import synthetic_clips  # noqa: E402
from gaip_mocap.models.translation_data import prepare  # noqa: E402

from onnx_fixture import tiny_model, tiny_pair  # noqa: E402,F401


def test_the_locked_grid_plants_the_feet_the_root_leaves_sliding(tiny_model, monkeypatch):  # noqa: F811
    engine = Engine(tiny_model[0], translation=False)
    clips = [prepare(c, engine, keep_pose=True) for c in synthetic_clips(2, 180, 3)]
    assert clips[0]["pose"].shape == (180, 24, 3, 3) and clips[0]["true_pose"].shape == (180, 24, 3, 3)
    # the true contacts and no velocity: at weight 0 the root stands still and the feet slide with the pose
    monkeypatch.setattr(TF, "predict", lambda net, c: (c["contact"].astype(np.float32), np.zeros((len(c["joints"]), 3))))
    free = TF.grid(None, clips, [0.0], lock=False)[0.0]
    held = TF.grid(None, clips, [0.0], lock=True)[0.0]
    assert "angle_cost_deg" in held and "angle_cost_deg" not in free
    assert held["foot_skate_cm_s"]["mean"] < free["foot_skate_cm_s"]["mean"] - 1.0
    assert held["drift_pct"] == free["drift_pct"]                       # the lock never moves the root


def test_the_choice_needs_both_bounds():
    def agg(drift, skate, cost=None):
        out = {"drift_pct": {"mean": drift}, "foot_skate_cm_s": {"mean": skate}}
        if cost is not None:
            out["angle_cost_deg"] = {"mean": cost}
        return out
    results = {1.0: agg(10, -1, 0.1), 0.5: agg(8, 0.5, 0.2), 0.0: agg(6, 0.0, 0.5)}
    assert TF.choose(results, 1.0) == 0.0
    assert TF.choose(results, 1.0, max_angle_cost=0.3) == 0.5
    assert TF.choose(results, -2.0, max_angle_cost=0.3) == 1.0           # none qualifies: TransPose's plain fusion


def test_a_grid_of_gains_is_keyed_by_pairs_and_the_gain_stretches_the_stride(tiny_model, monkeypatch):  # noqa: F811
    engine = Engine(tiny_model[0], translation=False)
    clips = [prepare(c, engine) for c in synthetic_clips(2, 180, 4)]
    monkeypatch.setattr(TF, "predict", lambda net, c: (np.ones((len(c["joints"]), 2), np.float32),
                                                       np.zeros((len(c["joints"]), 3))))
    res = TF.grid(None, clips, [1.0], gains=[1.0, 1.5])
    assert set(res) == {(1.0, 1.0), (1.0, 1.5)}
    assert res[(1.0, 1.5)]["root_err_cm"]["mean"] != res[(1.0, 1.0)]["root_err_cm"]["mean"]
    assert TF.choose({(1.0, 1.0): res[(1.0, 1.0)]}, -1e9) == (1.0, 1.0)


def _scaling_calls(model_path, monkeypatch, arg):
    """One prepared synthetic clip, the network's outputs stubbed (full contact, no velocity), and the list
    that records argument `arg` of every stride_scale.take_translation call."""
    from gaip_mocap.gaip_blender import stride_scale
    engine = Engine(model_path, translation=False)
    clips = [prepare(c, engine) for c in synthetic_clips(1, 180, 4)]
    calls = []
    real = stride_scale.take_translation
    monkeypatch.setattr(TF, "predict", lambda net, c: (np.ones((len(c["joints"]), 2), np.float32),
                                                       np.zeros((len(c["joints"]), 3))))
    monkeypatch.setattr(stride_scale, "take_translation", lambda *a: calls.append(a[arg]) or real(*a))
    return clips, calls


def test_a_grid_of_zupt_strengths_is_keyed_by_triples_and_runs_the_stride_scaling(tiny_model, monkeypatch):  # noqa: F811
    clips, calls = _scaling_calls(tiny_model[0], monkeypatch, 6)
    res = TF.grid(None, clips, [1.0], zupts=[0.0, 0.5])
    assert set(res) == {(1.0, 1.0, 0.0), (1.0, 1.0, 0.5)} and calls == [0.0, 0.5]
    assert TF.choose({(1.0, 1.0, 0.5): res[(1.0, 1.0, 0.5)]}, -1e9) == (1.0, 1.0, 0.0)   # none passes: plain


def test_a_grid_of_horizons_is_keyed_by_six_tuples_and_reaches_the_stride_scaling(tiny_model, monkeypatch):  # noqa: F811
    from gaip_mocap.gaip_blender import stride_scale
    clips, calls = _scaling_calls(tiny_model[0], monkeypatch, 9)
    res = TF.grid(None, clips, [1.0], zupts=[1.0], horizons=[0.6, 3.0])
    assert set(res) == {(1.0, 1.0, 1.0, 1.0, None, 0.6), (1.0, 1.0, 1.0, 1.0, None, 3.0)} and calls == [0.6, 3.0]
    assert TF._full((1.0, 1.0, 0.5)) == (1.0, 1.0, 0.5, 1.0, None, stride_scale.HORIZON_S)
    assert TF.choose({k: res[k] for k in list(res)[:1]}, -1e9) == (1.0, 1.0, 0.0, 1.0, None, stride_scale.HORIZON_S)


def test_the_guard_keeps_out_a_strength_that_pushes_other_motion_around(tiny_pair, monkeypatch):  # noqa: F811
    from gaip_mocap.gaip_blender import stride_scale
    engine = Engine(*tiny_pair[:2])
    clips = synthetic_clips(2, 150, 6)
    seen = []
    real = stride_scale.take_translation
    monkeypatch.setattr(stride_scale, "take_translation", lambda *a: seen.append(a[6]) or real(*a))
    keys = [(1.0, 1.0, 0.0), (1.0, 1.0, 1.0)]
    rises = TF.guard_rises(engine, {"val": clips}, keys)
    assert set(rises) == set(keys) and rises[(1.0, 1.0, 0.0)]["val"] == (0.0, 0.0)
    assert sorted(set(seen)) == [1.0]                    # strength 0 skips the scaling; 1 ran on every clip
    def agg(drift):
        return {"drift_pct": {"mean": drift}, "foot_skate_cm_s": {"mean": 0.0}, "angle_cost_deg": {"mean": 0.1}}
    results = {keys[0]: agg(9.0), keys[1]: agg(7.0)}
    fake = {keys[0]: {"val": (0.0, 0.0)}, keys[1]: {"val": (0.2, 0.6)}}   # skating rises 0.6 cm/s
    assert TF.choose(results, 1.0, 0.3, fake, 0.5) == keys[0]
    assert TF.choose(results, 1.0, 0.3, fake, 0.7) == keys[1]


def test_anchored_clips_fuse_from_the_anchored_feet_and_feed_the_graph_its_own_joints(tiny_pair):  # noqa: F811
    from gaip_mocap.gaip_blender import sensor_anchor
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    from gaip_mocap.gaip_blender.translation import TranslationModel

    engine = Engine(tiny_pair[0], translation=False, smooth=0, anchor=0)
    clip = synthetic_clips(1, 120, 5)[0]
    plain = prepare(clip, engine, keep_pose=True)
    anchored = prepare(clip, engine, keep_pose=True, anchor=1.0)
    assert "fuse_joints" not in plain
    assert np.array_equal(anchored["joints"], plain["joints"])          # the translation graph's input
    want = sensor_anchor.anchor(plain["pose"], plain["ori"], 1.0)
    assert np.abs(anchored["pose"] - want).max() < 1e-5
    assert np.abs(anchored["fuse_joints"] - root_relative_joints(want)).max() < 1e-5
    assert np.abs(anchored["fuse_joints"] - plain["joints"]).max() > 1e-3
    # the ONNX predictor is the graph run on the whole clip
    model = TranslationModel(tiny_pair[2])
    c, v = TF.onnx_predictor(model)(anchored)
    c2, v2 = model.run(anchored["ori"][None], anchored["acc"][None], anchored["joints"][None])
    assert np.array_equal(c, c2[0]) and np.array_equal(v, v2[0])
    # and the grid fuses from fuse_joints: the two clips' drift differs only through it
    grid_plain = TF.grid(TF.onnx_predictor(model), [plain], [1.0])[1.0]
    grid_anch = TF.grid(TF.onnx_predictor(model), [anchored], [1.0])[1.0]
    assert grid_plain["root_err_cm"]["mean"] != grid_anch["root_err_cm"]["mean"]


def test_a_grid_with_level_runs_the_step_leveling_after_the_scaling(tiny_model, monkeypatch):  # noqa: F811
    from gaip_mocap.gaip_blender import step_level
    clips, _ = _scaling_calls(tiny_model[0], monkeypatch, 6)
    seen = []
    real = step_level.take_translation
    monkeypatch.setattr(step_level, "take_translation", lambda *a: seen.append(a[3:5]) or real(*a))
    TF.grid(None, clips, [1.0], zupts=[0.0, 1.0], level=(0.75, 0.1))
    assert seen == [(0.75, 0.1), (0.75, 0.1)]
    TF.grid(None, clips, [1.0], zupts=[0.0, 1.0])
    assert len(seen) == 2                                   # no leveling unless asked

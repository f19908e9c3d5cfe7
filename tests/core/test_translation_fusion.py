"""models.translation_fusion: the foot_weight grid scores the feet the foot lock keys when asked, with
the lock's angle cost, and the choice honours both bounds."""
import numpy as np
import pytest

pytest.importorskip("torch")

from gaip_mocap.gaip_blender.engine import Engine  # noqa: E402
from gaip_mocap.models import translation_fusion as TF  # noqa: E402
from gaip_mocap.models.data import synthetic_clips  # noqa: E402
from gaip_mocap.models.translation_data import prepare  # noqa: E402

from onnx_fixture import tiny_model  # noqa: E402,F401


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

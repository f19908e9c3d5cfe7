"""`python -m gaip_blender evaluate` scores the root translation beside two baselines: on the walking
fixture with the shipped model files, and in place (no translation model) with the tiny model."""
import json
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.devtools.cli import main
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.importers import load_imu_file
from gaip_mocap.mocap_data import translation_metrics as TM
from onnx_fixture import tiny_model  # noqa: F401 (fixture)

WALK = Path(__file__).resolve().parents[1] / "fixtures" / "takes" / "cmu07_05_walk.gtake"
SHIPPED = Path(__file__).resolve().parents[2] / "models" / "gaip.onnx"


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_the_shipped_translation_beats_both_baselines_on_a_walk(tmp_path, capsys, mode):
    out = tmp_path / "res.json"
    assert main(["evaluate", "--model", str(SHIPPED), "--source", str(WALK), "--mode", mode, "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    m, base = res["metrics"], res["baselines"]
    assert set(base) == {"inplace", "acc_integration"} and res["translation"]["model"].endswith("translation.onnx")
    for key in TM.KEYS:
        assert m[key] is not None and set(m[key]) >= {"mean", "std"}
    # the figures are the engine's translation scored by mocap_data.translation_metrics
    rec = load_imu_file(WALK)
    sol = Engine(SHIPPED).solve(rec.require_calibrated(), rec.acc, rec.valid, mode=mode)
    want = TM.with_baselines(sol.trans, sol.joints, rec.acc, TM.true_world_joints(rec.gt_pose, rec.gt_trans))
    assert m["root_err_cm"]["mean"] == pytest.approx(want["estimate"]["root_err_cm"], rel=1e-4)
    assert base["inplace"]["drift_pct"]["mean"] == pytest.approx(want["inplace"]["drift_pct"], rel=1e-4)
    assert m["drift_pct"]["mean"] < base["inplace"]["drift_pct"]["mean"] / 3
    assert m["drift_pct"]["mean"] < base["acc_integration"]["drift_pct"]["mean"] / 3
    assert m["foot_skate_cm_s"]["mean"] < base["inplace"]["foot_skate_cm_s"]["mean"] - 20
    printed = capsys.readouterr().out
    assert "baseline: in place" in printed and "Drift (% dist)" in printed


def test_without_a_translation_model_only_the_baselines_are_scored(tmp_path, tiny_model):  # noqa: F811
    out = tmp_path / "res.json"
    assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(WALK), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert all(res["metrics"][k] is None for k in TM.KEYS)
    assert res["baselines"]["inplace"]["drift_pct"]["mean"] > 90      # a walk that stays put drifts by its length
    assert "no translation model" in res["translation"]["note"]
    assert np.isfinite(res["per_sequence"][0]["baselines"]["acc_integration"]["root_err_cm"])


def test_the_foot_lock_is_what_is_scored_and_the_json_says_so(tmp_path):
    """On the walk, the locked feet skate less than the pose's own; the pose figures are the engine's
    locked (or unlocked) pose scored by the metrics module."""
    from gaip_mocap.mocap_data.metrics import sequence_metrics
    rec = load_imu_file(WALK)
    res = {}
    for lock in ("on", "off"):
        out = tmp_path / f"{lock}.json"
        assert main(["evaluate", "--model", str(SHIPPED), "--source", str(WALK), "--foot-lock", lock,
                     "--json", str(out)]) == 0
        res[lock] = json.loads(out.read_text())
        pose = Engine(SHIPPED, foot_lock=lock == "on").solve(rec.require_calibrated(), rec.acc, rec.valid).pose
        want = sequence_metrics(pose, rec.gt_pose)
        assert res[lock]["per_sequence"][0]["ang_deg"] == pytest.approx(want["ang_deg"], rel=1e-5)
    assert res["on"]["foot_lock"] is True and res["off"]["foot_lock"] is False
    skate = {k: r["metrics"]["foot_skate_cm_s"]["mean"] for k, r in res.items()}
    assert skate["on"] < skate["off"] - 1.0
    assert res["on"]["metrics"]["drift_pct"]["mean"] == pytest.approx(res["off"]["metrics"]["drift_pct"]["mean"])

"""The shipped models/gaip.onnx is a trained model that matches its card (onnxruntime only, no torch)."""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from gaip_mocap.mocap_data import metrics as M  # noqa: E402
from gaip_mocap.gaip_blender.model_card import DEFAULT_MODEL, verify_model  # noqa: E402

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
pytestmark = pytest.mark.skipif(not DEFAULT_MODEL.exists(), reason="models/gaip.onnx not shipped")


def test_card_matches_the_file_and_documents_the_training():
    card, _ = verify_model()
    assert card["opset"] == 17 and card["fps"] == 60
    assert card["bytes"] <= 30e6 and DEFAULT_MODEL.stat().st_size == card["bytes"]
    train = card["training"]
    assert train["command"].startswith("python -m models.train --config ")
    assert train["config"]["model"]["arch"] == "gaip" and train["git_commit"]
    assert train["data"]["splits"]["train"]["minutes"] > 0 and train["data"]["splits"]["train"]["licences"]
    for mode in ("offline", "online"):
        for key in ("sip_deg", "ang_deg", "pos_cm", "jitter"):
            assert np.isfinite(card["metrics"][mode][key]["mean"])
    assert max(card["export"]["parity_max_abs_diff"].values()) < 1e-4
    # the online blend the engine applies is the one the card describes
    from gaip_mocap.gaip_blender.online_blend import WEIGHTS
    assert card["io"]["online_protocol"]["blend_weights"] == WEIGHTS.tolist()
    # a fine-tune's card holds its whole chain of starts, down to a recovered release or a fresh run
    start, depth = train.get("starts_from"), 0
    while start is not None and depth < 8:
        assert start["command"].startswith(("python -m models.train --config ", "python -m models.recover "))
        start, depth = start.get("starts_from"), depth + 1


@pytest.mark.parametrize("name,ratio", [
    ("cmu-daz_salsa_01_short.bvh", 0.3),              # CMU salsa (a training subject)
    ("HDM_bd_depositFloorR_001_120_short.amc", 0.75),  # HDM05: another lab (in 2.0.0's training data)
])
def test_trained_model_beats_the_rest_pose(name, ratio):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.mocap_data.imu_synth import synthesize
    from gaip_mocap.mocap_data.motion import load_smpl_motion
    motion = load_smpl_motion(FIXTURES / name)
    ori, acc = synthesize(motion)
    engine = Engine()
    rest = np.broadcast_to(np.eye(3), motion.local_rots.shape).copy()
    rest[:, 0] = ori[:, 5]                          # the same root, everything else at rest
    baseline = M.sequence_metrics(rest, motion.local_rots)["pos_cm"]
    for mode in ("offline", "online"):
        pose = engine.solve(ori, acc, mode=mode).pose
        err = M.sequence_metrics(pose, motion.local_rots)["pos_cm"]
        assert err < ratio * baseline, (mode, err, baseline)


def test_shipped_engine_chunks_a_long_take_within_a_tenth_of_a_degree():
    """The engine's chunk geometry for the shipped model (the card's tuning or the defaults) against the
    whole take in one window, on the bench's input (the example take, 3600 frames)."""
    from gaip_mocap.devtools.commands.bench import motion_frames
    from gaip_mocap.gaip_blender.engine import Engine, chunk_plan
    from gaip_mocap.gaip_blender.rotations import geodesic_angle
    ori, acc = motion_frames(3600)
    eng = Engine(threads=1)
    assert len(chunk_plan(len(ori), eng.chunk, eng.context)) >= 2       # really chunked
    whole = Engine(threads=1, chunk=len(ori)).solve_offline(ori, acc)
    err = np.degrees(geodesic_angle(eng.solve_offline(ori, acc), whole))
    assert err.mean() < 0.1, (err.mean(), err.max())
    seams = Engine(threads=1, chunk=eng.chunk, context=0, batch=eng.batch).solve_offline(ori, acc)
    assert np.degrees(geodesic_angle(seams, whole)).mean() > err.mean()   # the context is what does it

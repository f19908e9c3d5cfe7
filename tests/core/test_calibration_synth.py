"""Calibration in the loop when evaluating (mocap_data.calibration_synth, `evaluate --calibrate`): the
synthesised hold + T-pose go through gaip_blender.calibration; a perfect session removes the mounting
offsets, an imperfect T-pose leaves a residual that grows with its error, and calibrating a `field`
take beats scoring it uncorrected."""
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import geodesic_angle
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, IMU_NAMES
from gaip_mocap.mocap_data.calibration_synth import Session, aggregate, calibrated_take
from gaip_mocap.mocap_data.imu_realism import Realism, wants_calibration
from gaip_mocap.mocap_data.imu_synth import synthesize
from gaip_mocap.models.data import synthetic_clip

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "models" / "gaip.onnx"
FIXTURE = REPO / "tests" / "fixtures" / "mocap" / "cmu-cc_002_01_short.bvh"


@pytest.fixture(scope="module")
def clip():
    c = synthetic_clip(420, np.random.default_rng(4))
    return c["pose"].astype(np.float64), c["trans"].astype(np.float64)


def test_field_preset_and_mount_range():
    r = Realism.parse("field")
    assert (r.mount_min_deg, r.mount_max_deg, r.mount_deg) == (10, 20, 0)
    assert r.acc_noise == Realism.parse("realistic").acc_noise
    assert wants_calibration("field") and wants_calibration("field,acc=0.3")
    assert not wants_calibration("realistic") and not wants_calibration("mount=15")
    assert Realism.parse("light,acc=0.2").acc_noise == 0.2 and Realism.parse("light,acc=0.2").mount_deg == 3
    with pytest.raises(InputError):
        Realism.parse("realistic,mount_min=10,mount_max=20")   # two forms of mounting at once
    with pytest.raises(InputError):
        Realism.parse("mount_min=20,mount_max=10")


def test_perfect_session_recovers_the_mounting_offsets(clip):
    pose, trans = clip
    realism = Realism.parse("mount_min=10,mount_max=20")
    _, _, rep = calibrated_take(pose, trans, 60.0, realism, seed=7, session=Session(tpose_deg=0, hold_deg=0))
    raw = np.array(list(rep["uncorrected_per_sensor_deg"].values()))
    left = np.array(list(rep["per_sensor_deg"].values()))
    assert list(rep["per_sensor_deg"]) == list(IMU_NAMES)
    assert np.all((raw > 10 - 1e-6) & (raw < 20 + 1e-6)), raw      # the straps really were off 10-20 deg
    assert left.max() < 0.05, left                                  # and the calibration took it all out
    # the take's sensors are the ones imu_synth makes without calibration (same seed: same mounting)
    ori0, _ = synthesize(SimpleNamespace(local_rots=pose, trans=trans, fps=60.0), rng=7, realism=realism)
    glob, _ = forward_kinematics(pose, trans)
    mount = np.degrees(geodesic_angle(ori0, glob[:, list(IMU_JOINTS)])).mean(axis=0)
    np.testing.assert_allclose(mount, raw, atol=1e-3)


def test_calibrated_readings_match_the_bones_and_accelerations(clip):
    pose, trans = clip
    ori, acc, _ = calibrated_take(pose, trans, 60.0, Realism.parse("mount=12"), seed=1,
                                  session=Session(tpose_deg=0, hold_deg=0))
    glob, pos = forward_kinematics(pose, trans)
    _, acc0 = synthesize(SimpleNamespace(local_rots=pose, trans=trans, fps=60.0))
    assert np.degrees(geodesic_angle(ori, glob[:, list(IMU_JOINTS)])).max() < 0.05
    # past the first frames (the second difference reaches back into the move from the T-pose)
    np.testing.assert_allclose(acc[8:], acc0[8:], atol=1e-6)


def test_residual_grows_with_the_tpose_error(clip):
    pose, trans = clip
    realism = Realism.parse("field")
    res = [calibrated_take(pose, trans, 60.0, realism, seed=3, session=Session(tpose_deg=d, hold_deg=0))[2]
           for d in (0, 2, 5, 10)]
    means = [r["mean_deg"] for r in res]
    assert means[0] < 0.5                              # realistic sensor noise only
    assert all(a < b for a, b in zip(means, means[1:])), means
    assert means[2] > 2.5                              # 5 deg per joint compounds along the chain
    # the root is turned by exactly tpose_deg: the pelvis sensor keeps that much (hold perfect)
    assert res[2]["per_sensor_deg"]["pelvis"] == pytest.approx(5.0, abs=0.5)
    agg = aggregate(res)
    assert agg["mean_deg"]["mean"] == pytest.approx(np.mean(means), abs=1e-3)
    assert set(agg["per_sensor_deg"]) == set(IMU_NAMES)


def test_a_moving_session_is_rejected_by_the_calibration(clip):
    from gaip_mocap.gaip_blender.calibration import CalibrationError
    pose, trans = clip
    with pytest.raises(CalibrationError):   # 30 deg of noise per frame: the wizard's own check refuses it
        calibrated_take(pose, trans, 60.0, Realism(ori_noise_deg=30), seed=0)


def test_calibrating_a_field_take_beats_scoring_it_uncorrected(clip):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.mocap_data.metrics import sequence_metrics
    pose, trans = clip
    engine = Engine(SHIPPED, threads=1)
    realism = Realism.parse("field")
    ori_u, acc_u = synthesize(SimpleNamespace(local_rots=pose, trans=trans, fps=60.0), rng=5, realism=realism)
    ori_c, acc_c, _ = calibrated_take(pose, trans, 60.0, realism, seed=5)
    ang_u = sequence_metrics(engine.solve_offline(ori_u, acc_u), pose)["ang_deg"]
    ang_c = sequence_metrics(engine.solve_offline(ori_c, acc_c), pose)["ang_deg"]
    assert ang_c < ang_u - 1.0, (ang_c, ang_u)


def _evaluate(tmp_path, name, *extra):
    from gaip_mocap.devtools.cli import main
    out = tmp_path / f"{name}.json"
    rc = main(["evaluate", "--model", str(SHIPPED), "--source", str(FIXTURE), "--json", str(out), *extra])
    assert rc == 0
    return json.loads(out.read_text())


def test_evaluate_calibrate_json_and_field_implies_it(tmp_path):
    pytest.importorskip("gaip_mocap.mocap_data.motion")
    field = _evaluate(tmp_path, "field", "--noise", "field")
    raw = _evaluate(tmp_path, "raw", "--noise", "field", "--no-calibrate")
    assert "calibration" not in raw and "calibration" not in raw["per_sequence"][0]
    for res in (field, raw):    # today's keys are all there
        assert {"model", "mode", "sequences", "frames", "metrics", "per_sequence"} <= set(res)
        for key in ("sip_deg", "ang_deg", "pos_cm", "jitter"):
            assert set(res["metrics"][key]) == {"mean", "std"}
    cal = field["calibration"]
    assert set(cal["per_sensor_deg"]) == set(IMU_NAMES) and set(cal["mean_deg"]) == {"mean", "std"}
    assert cal["noise"]["mount_max_deg"] == 20 and cal["session"]["tpose_deg"] == 3.0
    seq = field["per_sequence"][0]["calibration"]
    assert set(seq["per_sensor_deg"]) == set(IMU_NAMES)
    assert seq["mean_deg"] == pytest.approx(np.mean(list(seq["per_sensor_deg"].values())), abs=2e-3)
    assert seq["uncorrected_mean_deg"] > 10 > seq["mean_deg"]
    assert field["metrics"]["ang_deg"]["mean"] < raw["metrics"]["ang_deg"]["mean"]
    # a perfect session leaves less than the default imperfect one
    perfect = _evaluate(tmp_path, "perfect", "--noise", "field", "--tpose-deg", "0", "--hold-deg", "0")
    assert perfect["calibration"]["mean_deg"]["mean"] < 0.5 < cal["mean_deg"]["mean"]


def test_session_settings_need_calibrate(tmp_path, capsys):
    from gaip_mocap.devtools.cli import main
    rc = main(["evaluate", "--model", str(SHIPPED), "--source", str(FIXTURE), "--tpose-deg", "4"])
    assert rc == 1 and "--calibrate" in capsys.readouterr().err

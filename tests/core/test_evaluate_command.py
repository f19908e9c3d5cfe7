"""`python -m gaip_blender evaluate` on takes with ground truth (and on mocap when the readers exist)."""
import json
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.devtools.cli import main
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.mocap_data.imu_synth import synthesize_from_fk
from gaip_mocap.mocap_data.metrics import jitter_of_positions, joint_positions, sequence_metrics
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, matrix_to_quat
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from onnx_fixture import tiny_model  # noqa: F401 (fixture)


def smooth_pose(num, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(num)[:, None, None] / 60.0
    aa = rng.uniform(0.1, 0.5, (24, 3)) * np.sin(2 * np.pi * rng.uniform(0.3, 1.0, (24, 3)) * t
                                                   + rng.uniform(0, 6, (24, 3)))
    return axis_angle_to_matrix(aa)


def write_gt_take(path, num, seed, ground_truth=True):
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration

    pose = smooth_pose(num, seed)
    trans = np.zeros((num, 3))
    glob, pos = forward_kinematics(pose, trans)
    ori, acc = synthesize_from_fk(glob, pos, 60.0)
    with TakeWriter(path, 60, IMU_NAMES, calibration=identity_calibration(6), ground_truth=ground_truth,
                    metadata={"name": path.stem}) as w:
        w.append_many(np.arange(num) / 60, matrix_to_quat(ori), acc, None,
                      *((pose, trans) if ground_truth else (None, None)))
    return ori, acc, pose


def test_evaluate_takes_writes_the_documented_json(tmp_path, tiny_model, capsys):  # noqa: F811
    src = tmp_path / "takes"
    src.mkdir()
    a = write_gt_take(src / "a.gtake", 90, 1)
    b = write_gt_take(src / "b.gtake", 70, 2)
    out = tmp_path / "res.json"
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(src), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert set(res) == {"model", "mode", "sequences", "frames", "metrics", "per_sequence", "baselines",
                        "translation", "smooth", "truth_jitter", "foot_lock", "anchor", "mirror"}
    assert res["mirror"] is True and Engine(*tiny_model).mirror   # offline, the engine's default
    assert res["foot_lock"] is False       # the tiny model has no root translation: nothing to lock
    assert res["anchor"] == Engine(*tiny_model).anchor == 1.0
    assert res["mode"] == "offline" and res["sequences"] == 2 and res["frames"] == 160
    assert res["smooth"] == Engine(*tiny_model).smooth > 0
    want = [jitter_of_positions(joint_positions(t[2]), 60.0) / 100 for t in (a, b)]
    assert [s["truth_jitter"] for s in res["per_sequence"]] == pytest.approx(want, rel=1e-4)  # float32 in the take
    assert res["truth_jitter"]["mean"] == pytest.approx(np.mean(want)) and want[0] > 0
    assert set(res["metrics"]) == {"sip_deg", "ang_deg", "pos_cm", "jitter", "mesh_cm", "root_err_cm", "drift_pct",
                                   "foot_skate_cm_s"}
    assert res["metrics"]["mesh_cm"] is None
    per = {s["name"]: s for s in res["per_sequence"]}
    # the per-sequence figures are the engine's output scored by the metrics module
    expect = sequence_metrics(Engine(*tiny_model).solve_offline(a[0], a[1]), a[2])
    for key in ("sip_deg", "ang_deg", "pos_cm", "jitter"):
        assert per["a"][key] == pytest.approx(expect[key], rel=1e-5)
        vals = [per["a"][key], per["b"][key]]
        assert res["metrics"][key]["mean"] == pytest.approx(np.mean(vals))
        assert res["metrics"][key]["std"] == pytest.approx(np.std(vals))
    table = capsys.readouterr().out
    assert "SIP err (deg)" in table and "mean ± std" in table and "n/a" in table


def test_smooth_zero_scores_the_raw_output_and_is_recorded(tmp_path, tiny_model):  # noqa: F811
    a = write_gt_take(tmp_path / "a.gtake", 90, 1)
    out = {s: tmp_path / f"s{s}.json" for s in ("0", "2.5")}
    for s, path in out.items():
        assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "a.gtake"),
                     "--smooth", s, "--anchor", "0", "--json", str(path)]) == 0
    res = {s: json.loads(p.read_text()) for s, p in out.items()}
    assert res["0"]["smooth"] == 0.0 and res["2.5"]["smooth"] == 2.5 and res["0"]["anchor"] == 0.0
    for s, sigma in (("0", 0), ("2.5", 2.5)):
        want = sequence_metrics(Engine(*tiny_model, smooth=sigma, anchor=0).solve_offline(a[0], a[1]), a[2])
        assert res[s]["per_sequence"][0]["jitter"] == pytest.approx(want["jitter"], rel=1e-5)
    assert res["2.5"]["metrics"]["jitter"]["mean"] < 0.5 * res["0"]["metrics"]["jitter"]["mean"]
    with pytest.raises(SystemExit):
        main(["evaluate", "--model", str(tiny_model[0]), "--source", str(a), "--smooth", "-1"])


def test_anchor_sets_the_sensor_anchoring_that_is_scored_and_recorded(tmp_path, tiny_model):  # noqa: F811
    a = write_gt_take(tmp_path / "a.gtake", 90, 1)
    res = {}
    for strength in ("0", "0.5", "1"):
        path = tmp_path / f"a{strength}.json"
        assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "a.gtake"),
                     "--anchor", strength, "--json", str(path)]) == 0
        res[strength] = json.loads(path.read_text())
        assert res[strength]["anchor"] == float(strength)
        want = sequence_metrics(Engine(*tiny_model, anchor=float(strength)).solve_offline(a[0], a[1]), a[2])
        assert res[strength]["per_sequence"][0]["ang_deg"] == pytest.approx(want["ang_deg"], rel=1e-5)
    # the tiny model's sensor bones are far from its sensors: anchoring them to the truth's lowers the error
    angles = [res[s]["metrics"]["ang_deg"]["mean"] for s in ("0", "0.5", "1")]
    assert angles[0] > angles[1] > angles[2]
    for bad in ("-0.5", "1.5", "strong"):
        with pytest.raises(SystemExit):
            main(["evaluate", "--model", str(tiny_model[0]), "--source", str(a), "--anchor", bad])


def test_mesh_error_with_a_user_smpl_model(tmp_path, tiny_model):  # noqa: F811
    from test_metrics import toy_smpl

    toy_smpl(tmp_path / "toy.npz", np.random.default_rng(0))
    write_gt_take(tmp_path / "d.gtake", 40, 7)
    out = tmp_path / "mesh.json"
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "d.gtake"),
               "--smpl-model", str(tmp_path / "toy.npz"), "--json", str(out)])
    res = json.loads(out.read_text())
    assert rc == 0 and res["metrics"]["mesh_cm"]["mean"] > 0
    assert res["per_sequence"][0]["mesh_cm"] == res["metrics"]["mesh_cm"]["mean"]


def test_online_mode_uses_the_online_protocol(tmp_path, tiny_model):  # noqa: F811
    ori, acc, pose = write_gt_take(tmp_path / "c.gtake", 80, 3)
    out = tmp_path / "on.json"
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "c.gtake"),
               "--mode", "online", "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    expect = sequence_metrics(Engine(*tiny_model).solve_online(ori, acc), pose)
    assert res["mode"] == "online" and res["online_blend"] is True
    assert res["per_sequence"][0]["ang_deg"] == pytest.approx(expect["ang_deg"], rel=1e-5)
    # --online-blend off is the paper's protocol (index 20 alone), and it is a different result
    out_off = tmp_path / "off.json"
    assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "c.gtake"),
                 "--mode", "online", "--online-blend", "off", "--json", str(out_off)]) == 0
    off = json.loads(out_off.read_text())
    plain = sequence_metrics(Engine(*tiny_model, online_blend=False).solve_online(ori, acc), pose)
    assert off["online_blend"] is False
    assert off["per_sequence"][0]["ang_deg"] == pytest.approx(plain["ang_deg"], rel=1e-5)
    assert off["per_sequence"][0]["jitter"] != pytest.approx(res["per_sequence"][0]["jitter"], rel=1e-3)


def test_failed_source_is_reported_and_others_continue(tmp_path, tiny_model, capsys):  # noqa: F811
    write_gt_take(tmp_path / "good.gtake", 40, 4)
    write_gt_take(tmp_path / "nogt.gtake", 40, 5, ground_truth=False)
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "good.gtake"),
               str(tmp_path / "nogt.gtake")])
    err = capsys.readouterr().err
    assert rc == 1 and "nogt.gtake" in err and "no ground-truth pose" in err


def test_bad_model_stops_before_any_work(tmp_path, capsys):
    write_gt_take(tmp_path / "x.gtake", 30, 6)
    rc = main(["evaluate", "--model", str(tmp_path / "missing.onnx"), "--source", str(tmp_path)])
    assert rc == 1 and "not found" in capsys.readouterr().err


def _mocap_clip():
    repo = Path(__file__).resolve().parents[2]
    found = sorted(repo.glob("tests/fixtures/**/*.bvh"))
    corpus = repo.parent / "shared" / "data" / "mocap" / "cmu-daz" / "salsa" / "10.bvh"
    return found[0] if found else (corpus if corpus.is_file() else None)


def test_mocap_source_synthesises_imus(tmp_path, tiny_model):  # noqa: F811
    motion = pytest.importorskip("mocap_data.motion")
    if not hasattr(motion, "load_smpl_motion"):
        pytest.skip("mocap readers not there")
    clip = _mocap_clip()
    if clip is None:
        pytest.skip("no mocap clip (tests/fixtures or the shared corpus)")
    out = tmp_path / "m.json"
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(clip), "--noise", "light",
               "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    gt = motion.load_smpl_motion(clip)
    assert res["frames"] == len(gt.local_rots) and res["metrics"]["ang_deg"]["mean"] > 0
    # same seed rule as `synth`: the run is reproducible
    out2 = tmp_path / "m2.json"
    main(["evaluate", "--model", str(tiny_model[0]), "--source", str(clip), "--noise", "light",
          "--json", str(out2)])
    assert json.loads(out2.read_text())["metrics"] == res["metrics"]


def test_mirror_sets_the_mirror_mean_that_is_scored_and_recorded(tmp_path, tiny_model):  # noqa: F811
    a = write_gt_take(tmp_path / "a.gtake", 90, 1)
    res = {}
    for flag in ("on", "off"):
        path = tmp_path / f"a{flag}.json"
        assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "a.gtake"),
                     "--mirror", flag, "--json", str(path)]) == 0
        res[flag] = json.loads(path.read_text())
        assert res[flag]["mirror"] is (flag == "on")
        want = sequence_metrics(Engine(*tiny_model, mirror=flag == "on").solve_offline(a[0], a[1]), a[2])
        assert res[flag]["per_sequence"][0]["ang_deg"] == pytest.approx(want["ang_deg"], rel=1e-5)
    assert res["on"]["per_sequence"][0]["ang_deg"] != pytest.approx(res["off"]["per_sequence"][0]["ang_deg"], rel=1e-4)
    online = tmp_path / "online.json"
    assert main(["evaluate", "--model", str(tiny_model[0]), "--source", str(tmp_path / "a.gtake"), "--mode", "online",
                 "--json", str(online)]) == 0
    assert json.loads(online.read_text())["mirror"] is False   # online solves never mirror

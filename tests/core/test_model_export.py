"""ONNX export of the GAIP graph: round trip, parity torch vs onnxruntime, the I/O contract."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from gaip_mocap.gaip_blender import rotations as R  # noqa: E402
from gaip_mocap.gaip_blender import skeleton as S  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402
from gaip_mocap.gaip_blender.model_card import verify_model  # noqa: E402
from gaip_mocap.models.data import synthetic_clip  # noqa: E402
from gaip_mocap.models.export import OPSET, export_onnx, ort_session, random_inputs  # noqa: E402
from gaip_mocap.models.export import main as export_main  # noqa: E402
from gaip_mocap.models.inference_graph import InferenceGraph  # noqa: E402
from onnx_fixture import tiny_model  # noqa: E402,F401 (a fixture)
from gaip_mocap.models.normalisation import normalise  # noqa: E402
from gaip_mocap.models.regressor import build_model  # noqa: E402


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    graph = InferenceGraph(build_model({"arch": "gaip", "hidden": 16, "dropout": 0.0})).eval()
    path = export_onnx(graph, tmp_path_factory.mktemp("onnx") / "m.onnx")
    return graph, path, ort_session(path)


def _motion(frames=90, seed=3):
    clip = synthetic_clip(frames, np.random.default_rng(seed))
    return clip["ori"][None], clip["acc"][None], clip


def _run_both(graph, sess, ori, acc):
    with torch.no_grad():
        tp, tj = graph(torch.from_numpy(ori), torch.from_numpy(acc))
    op, oj = sess.run(["pose", "joints"], {"ori": ori, "acc": acc})
    return tp.numpy(), tj.numpy(), op, oj


@pytest.mark.parametrize("source", ["random", "motion"])
def test_parity_torch_vs_onnxruntime(exported, source):
    graph, _, sess = exported
    if source == "random":      # batch and length differ from the export's example (2, 30)
        ori, acc = random_inputs(np.random.default_rng(1), 3, 47)
    else:
        ori, acc, _ = _motion()
    tp, tj, op, oj = _run_both(graph, sess, ori, acc)
    assert op.shape == ori.shape[:2] + (24, 3, 3) and oj.shape == ori.shape[:2] + (24, 3)
    assert np.abs(tp - op).max() < 1e-4 and np.abs(tj - oj).max() < 1e-4


def test_outputs_are_a_valid_smpl_pose(exported):
    _, _, sess = exported
    ori, acc, _ = _motion()
    pose, joints = sess.run(["pose", "joints"], {"ori": ori, "acc": acc})
    pose, joints = pose[0].astype(np.float64), joints[0].astype(np.float64)
    eye = np.eye(3)
    assert np.allclose(pose @ np.swapaxes(pose, -1, -2), eye, atol=1e-5)
    assert np.allclose(np.linalg.det(pose), 1.0, atol=1e-5)
    assert np.allclose(pose[:, 0], ori[0, :, 5], atol=1e-6)                    # root = pelvis sensor
    ignored = [j for j in S.IGNORED_JOINTS if j != 0]
    assert np.array_equal(pose[:, ignored], np.broadcast_to(eye, pose[:, ignored].shape))
    _, pos = forward_kinematics(pose)                                            # geometric check
    assert np.allclose(joints, pos - pos[:, :1], atol=1e-5)


def test_graph_uses_standard_ops_at_opset_17(exported):
    _, path, sess = exported
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    assert {o.domain for o in model.opset_import} <= {"", "ai.onnx"}
    assert [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")] == [OPSET]
    assert {n.domain for n in model.graph.node} <= {"", "ai.onnx"}
    dims = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
            for i in list(model.graph.input) + list(model.graph.output)}
    assert dims["ori"][:2] == dims["acc"][:2] == dims["pose"][:2] == ["B", "T"]


def test_normalisation_removes_a_global_rotation():
    ori, acc, _ = _motion(20)
    q = R.axis_angle_to_matrix(np.array([0.3, -1.2, 0.7])).astype(np.float32)
    ori, acc = torch.from_numpy(ori), torch.from_numpy(acc)
    rot_ori = torch.from_numpy(q) @ ori
    rot_acc = (torch.from_numpy(q) @ acc.unsqueeze(-1)).squeeze(-1)
    a, b = normalise(ori, acc), normalise(rot_ori, rot_acc)
    assert torch.allclose(a[..., :5, :], b[..., :5, :], atol=1e-4)     # eq. 5-6: root frame
    assert torch.allclose(a[..., 5, :3], b[..., 5, :3], atol=1e-4)     # root acc in root frame
    assert not torch.allclose(a[..., 5, 3:], b[..., 5, 3:], atol=1e-2)  # root keeps its global rotation
    assert torch.allclose(a[..., 5, 3:].reshape(1, 20, 3, 3), ori[..., 5, :, :])


def test_export_cli_writes_a_card_the_engine_accepts(tmp_path):
    import signal
    from gaip_mocap.models.train import main as train_main
    run = tmp_path / "run"
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert train_main(["--config", "models/configs/tiny.json", "--synthetic", "2", "--out", str(run),
                       "--steps", "2"]) == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers  # given back
    out = tmp_path / "gaip.onnx"
    assert export_main(["--checkpoint", str(run / "best.pt"), "--out", str(out), "--no-metrics",
                        "--inference", "600,32,3"]) == 0
    card, _ = verify_model(out, tmp_path / "gaip.json")
    assert card["training"]["config"]["name"] == "tiny" and card["opset"] == OPSET
    assert max(card["export"]["parity_max_abs_diff"].values()) < 1e-4
    from gaip_mocap.gaip_blender.engine import Engine
    eng = Engine(out)                                        # the card's geometry reaches the engine
    assert (eng.chunk, eng.context, eng.batch) == (600, 32, 3) == tuple(card["inference"].values())
    with pytest.raises(SystemExit, match="three integers"):
        export_main(["--checkpoint", str(run / "best.pt"), "--out", str(out), "--no-metrics", "--inference", "600,32"])


def test_chunk_sweep_recommends_a_geometry_within_its_limit(tiny_model, capsys):
    from gaip_mocap.models.chunk_sweep import main as sweep_main
    assert sweep_main(["--onnx", str(tiny_model[0]), "--cache", "", "--rounds", "1", "--limit-deg", "0.1"]) == 0
    out = capsys.readouterr().out
    rows = [ln.split() for ln in out.splitlines() if ln[:6].strip().isdigit()]
    assert len(rows) >= 5 and all(float(r[4]) >= 0 for r in rows)
    rec = [ln for ln in out.splitlines() if ln.startswith("recommended: --inference ")]
    chunk, context, batch = (int(v) for v in rec[0].split()[2].split(","))
    row = next(r for r in rows if (int(r[0]), int(r[1]), int(r[2])) == (chunk, context, batch))
    assert float(row[4]) < 0.1                                # what it recommends is within the limit


def test_card_records_a_recovered_start_and_whether_crosslab_was_trained_on(tmp_path):
    import json

    import torch
    from gaip_mocap.models.export import init_record, trained_on
    cache = tmp_path / "cache"
    cache.mkdir()
    clips = [{"id": "a", "split": "train", "subject": "cmu:2"}, {"id": "b", "split": "crosslab", "subject": "hdm05:bd"},
             {"id": "c", "split": "crosslab", "subject": "hdm05:bk"}]
    (cache / "manifest.json").write_text(json.dumps({"version": 1, "clips": clips}))
    cfg = lambda split: {"data": {"train_split": split}}  # noqa: E731
    assert not trained_on(cfg("train"), "crosslab", cache)
    assert trained_on(cfg(["train", "crosslab"]), "crosslab", cache)
    assert trained_on(cfg(["train", "hdm05:bk"]), "crosslab", cache)          # one actor is enough
    assert trained_on(cfg(["train", "crosslab_report"]), "train", cache)
    assert trained_on(cfg(["train", "crosslab_select"]), "crosslab_select", cache)     # groups as splits
    assert not trained_on(cfg(["train", "crosslab_select"]), "crosslab_report", cache)
    ckpt = tmp_path / "start.pt"
    torch.save({"cfg": {"model": {"hidden": 16}}, "step": 0,
                "recovered_from": {"onnx": "models/gaip.onnx", "version": "9.9.9", "sha256": "ab" * 32}}, ckpt)
    rec = init_record(ckpt)
    assert rec["recovered_from"] == {"onnx": "models/gaip.onnx", "version": "9.9.9", "sha256": "ab" * 32}
    assert rec["command"] == f"python -m models.recover --onnx models/gaip.onnx --out {ckpt}" and rec["hidden"] == 16
    assert init_record(tmp_path / "missing.pt") == {"checkpoint": str(tmp_path / "missing.pt")}


def test_card_records_the_whole_chain_of_fine_tunes_back_to_the_recovered_start(tmp_path):
    import torch
    from gaip_mocap.models.export import init_record
    root = tmp_path / "start.pt"
    torch.save({"cfg": {"model": {"hidden": 16}}, "step": 0,
                "recovered_from": {"onnx": "old.onnx", "version": "1.0.0", "sha256": "cd" * 32}}, root)
    stage = tmp_path / "stage1.pt"   # a committed stage whose config is in models/configs
    torch.save({"cfg": {"name": "gaip2_all", "model": {"hidden": 16}, "data": {"train_split": ["train", "crosslab"]},
                        "augment": {"realism": "light"}, "train": {"init_from": str(root)}},
                "step": 300, "elapsed_s": 600.0}, stage)
    rec = init_record(stage)
    assert rec["config_path"] == "models/configs/gaip2_all.json" and rec["steps"] == 300
    assert rec["command"] == "python -m models.train --config models/configs/gaip2_all.json --fresh"
    assert rec["augment"] == {"realism": "light"} and rec["train_split"] == ["train", "crosslab"]
    assert rec["wall_time_min"] == 10.0
    assert rec["starts_from"]["recovered_from"]["version"] == "1.0.0"
    assert "starts_from" not in rec["starts_from"]
    # a config name the repository does not hold gets no made-up command
    torch.save({"cfg": {"name": "nowhere", "model": {"hidden": 16}, "train": {}}, "step": 5}, stage)
    assert "command" not in init_record(stage)

"""models/lean_onnx_graph.py: the hand-written ONNX graph computes what the torch InferenceGraph computes."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from gaip_mocap.gaip_blender import skeleton as S  # noqa: E402
from gaip_mocap.gaip_blender.engine import Engine  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402
from gaip_mocap.gaip_blender.model_card import write_card  # noqa: E402
from gaip_mocap.models import lean_onnx_graph as lean_graph  # noqa: E402
from gaip_mocap.models.data import synthetic_clip  # noqa: E402
from gaip_mocap.models.export import OPSET, export_onnx, ort_session, random_inputs  # noqa: E402
from gaip_mocap.models.inference_graph import InferenceGraph  # noqa: E402
from gaip_mocap.models.regressor import build_model  # noqa: E402

CONFIGS = {
    "gaip": {"arch": "gaip", "hidden": 16},
    "no_sgc": {"arch": "gaip", "hidden": 12, "use_sgc": False},
    "uni_acc": {"arch": "gaip", "hidden": 8, "uni_adjacency": True, "acc_scale": 0.5},
}


def _graph(cfg, seed=0):
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    graph = InferenceGraph(build_model(cfg)).eval()
    with torch.no_grad():                      # trained-like: s-GC weights and offsets away from init
        for stage in (graph.regressor.r_l, graph.regressor.r_a, graph.regressor.r_p):
            for m in stage.sgc:
                if hasattr(m, "offset"):
                    m.weight.add_(0.3 * torch.randn_like(m.weight))
                    m.offset.add_(0.1 * torch.randn_like(m.offset))
    return graph


@pytest.fixture(scope="module")
def lean_and_torch(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lean")
    out = {}
    for name, cfg in CONFIGS.items():
        graph = _graph(cfg)
        out[name] = (graph, export_onnx(graph, folder / f"{name}_lean.onnx", lean=True),
                     export_onnx(graph, folder / f"{name}_torch.onnx"))
    return out


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_lean_graph_reproduces_the_torch_module(lean_and_torch, name):
    graph, lean_path, torch_path = lean_and_torch[name]
    sess = ort_session(lean_path)
    clip = synthetic_clip(70, np.random.default_rng(2))
    inputs = [random_inputs(np.random.default_rng(1), 3, 41), (clip["ori"][None], clip["acc"][None]),
              random_inputs(np.random.default_rng(4), 1, 26)]
    for ori, acc in inputs:
        with torch.no_grad():
            tp, tj = graph(torch.from_numpy(ori), torch.from_numpy(acc))
        lp, lj = sess.run(["pose", "joints"], {"ori": ori, "acc": acc})
        assert lp.shape == ori.shape[:2] + (24, 3, 3) and lj.shape == ori.shape[:2] + (24, 3)
        assert np.abs(lp - tp.numpy()).max() < 1e-4
        assert np.abs(lj - tj.numpy()).max() < 1e-4
    lean, full = onnx.load(str(lean_path)), onnx.load(str(torch_path))
    assert lean.producer_name == "models.lean_onnx_graph"
    assert len(lean.graph.node) < len(full.graph.node) / 2


def test_lean_graph_is_a_valid_pose_with_standard_ops(lean_and_torch, tmp_path):
    _, path, _ = lean_and_torch["gaip"]
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    assert {o.domain for o in model.opset_import} <= {"", "ai.onnx"}
    assert [o.version for o in model.opset_import] == [OPSET]
    clip = synthetic_clip(50, np.random.default_rng(5))
    ori, acc = clip["ori"][None], clip["acc"][None]
    pose, joints = ort_session(path).run(["pose", "joints"], {"ori": ori, "acc": acc})
    pose, joints = pose[0].astype(np.float64), joints[0].astype(np.float64)
    eye = np.eye(3)
    assert np.allclose(pose @ np.swapaxes(pose, -1, -2), eye, atol=1e-5)
    assert np.allclose(np.linalg.det(pose), 1.0, atol=1e-5)
    assert np.array_equal(pose[:, 0], ori[0, :, 5].astype(np.float64))            # root = pelvis sensor
    ignored = [j for j in S.IGNORED_JOINTS if j != 0]
    assert np.array_equal(pose[:, ignored], np.broadcast_to(eye, pose[:, ignored].shape))
    _, pos = forward_kinematics(pose)
    assert np.allclose(joints, pos - pos[:, :1], atol=1e-5)
    # the engine verifies it like any exported model (card written from the file)
    write_card(path, tmp_path / "lean.json", version="test-lean")
    eng = Engine(path, tmp_path / "lean.json")
    assert eng.solve_offline(ori[0], acc[0]).shape == (50, 24, 3, 3)


def test_unsupported_architectures_fall_back_to_the_torch_export(tmp_path):
    torch.manual_seed(0)
    graph = InferenceGraph(build_model({"arch": "transpose", "hidden": 8})).eval()   # LSTM peer
    assert not lean_graph.supports(graph.regressor)
    path = export_onnx(graph, tmp_path / "t.onnx", lean=True)
    assert onnx.load(str(path)).producer_name != "models.lean_onnx_graph"

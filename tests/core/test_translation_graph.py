"""The exported translation graph (models/translation_graph.py) computes what the trained network does:
torch lean form == TranslationGraph, and onnxruntime on the export == both, at batch 1 and 3."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.gaip_blender.model_card import open_session  # noqa: E402
from gaip_mocap.models.translation_export import export_onnx, random_inputs  # noqa: E402
from gaip_mocap.models.translation_graph import LeanTranslationGraph  # noqa: E402
from gaip_mocap.models.translation_net import TranslationGraph, TranslationNet  # noqa: E402


def test_the_lean_graph_is_the_trained_function(tmp_path):
    torch.manual_seed(3)
    net = TranslationNet({"hidden": 16, "layers": 2, "dropout": 0.0})
    for p in net.parameters():                      # weights well away from init, biases too
        p.data.normal_(0, 0.3)
    plain, lean = TranslationGraph(net).eval(), LeanTranslationGraph(net).eval()
    rng = np.random.default_rng(1)
    path = export_onnx(lean, tmp_path / "t.onnx")
    sess = open_session(path)
    for batch, frames in ((1, 26), (3, 40)):
        o, a, j = random_inputs(rng, batch, frames)
        with torch.no_grad():
            want = plain(torch.from_numpy(o), torch.from_numpy(a), torch.from_numpy(j))
            got = lean(torch.from_numpy(o), torch.from_numpy(a), torch.from_numpy(j))
        for w, g in zip(want, got):
            assert float((w - g).abs().max()) < 1e-5
        onnx_out = sess.run(["contact", "velocity"], {"ori": o, "acc": a, "joints": j})
        for w, g in zip(want, onnx_out):
            assert np.abs(w.numpy() - g).max() < 1e-4
        assert float(want[1].abs().max()) > 0.1     # a real velocity, not zeros on both sides

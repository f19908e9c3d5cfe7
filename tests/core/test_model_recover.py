"""models/recover.py: a trainable checkpoint recovered from a lean ONNX graph computes the same pose as
the graph (the shipped 1.1.0 included), and train.init_from starts a run from it."""
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from gaip_mocap.models.data import prepare, synthetic_clips  # noqa: E402
from gaip_mocap.models.recover import graph_parity, recover  # noqa: E402
from gaip_mocap.models.regressor import build_model  # noqa: E402
from gaip_mocap.models.train import load_config, main  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def clips():
    return [prepare(c) for c in synthetic_clips(3, 600, 5)]


def _random_cascade(cfg, seed=1):
    torch.manual_seed(seed)
    reg = build_model(cfg["model"]).eval()
    with torch.no_grad():      # s-GC kernels and offsets away from their init, so the folding is not trivial
        for name, p in reg.named_parameters():
            if name.endswith(("weight", "offset")) and ".sgc." in name:
                p.add_(0.3 * torch.randn_like(p))
    return reg


def test_recovered_tiny_cascade_computes_the_same_pose(tmp_path, clips):
    import onnx

    from gaip_mocap.models.lean_onnx_graph import build_model as lean_build
    cfg = load_config("models/configs/tiny.json")
    reg = _random_cascade(cfg)
    path = tmp_path / "tiny.onnx"
    onnx.save(lean_build(reg, 17), str(path))
    back, report = recover(path, cfg, clips, windows=12, window=128)
    assert graph_parity(back, path, clips, 17) < 1e-4
    x = clips[0]
    ori, acc = torch.from_numpy(x["ori"][None, :200]), torch.from_numpy(x["acc"][None, :200])
    with torch.no_grad():
        a, b = reg(ori, acc)["rot6d"], back.eval()(ori, acc)["rot6d"]
    assert float((a - b).abs().max()) < 1e-4
    # the s-GC were folded away (projection zero: the residual alone), yet the graph is the same
    assert all(float(m.proj.weight.detach().abs().max()) == 0.0 for st in (back.r_l, back.r_a, back.r_p) for m in st.sgc)
    assert report["x_fit_max"][0] < 1e-9


def test_shipped_model_is_recoverable(clips):
    import json
    onnx_path = REPO / "models" / "gaip.onnx"
    card = json.loads((REPO / "models" / "gaip.json").read_text())
    back, report = recover(onnx_path, card["training"]["config"], clips, windows=16, window=128)
    assert graph_parity(back, onnx_path, clips, int(card["opset"])) < 1e-4
    assert report["rot_head_fit_max"] < 1e-6 and report["pos_fold_fit_max"] < 1e-6


def test_init_from_starts_a_run_from_the_checkpoint(tmp_path, clips):
    cfg = load_config("models/configs/tiny.json")
    reg = _random_cascade(cfg, seed=4)
    init = tmp_path / "init.pt"
    torch.save({"cfg": cfg, "step": 0, "model": reg.state_dict(), "disc": None}, init)
    out = tmp_path / "run"
    assert main(["--config", "models/configs/tiny.json", "--synthetic", "2", "--out", str(out), "--steps", "0",
                 "--set", f"train.init_from={init}"]) == 0
    st = torch.load(out / "last.pt", weights_only=False)
    assert st["step"] == 0
    for k, v in reg.state_dict().items():
        assert torch.equal(st["model"][k], v), k
    assert np.isfinite(sum(float(v.float().abs().sum()) for v in st["model"].values()))


def test_a_missing_init_from_says_where_such_states_went(tmp_path):
    missing = tmp_path / "models" / "checkpoints" / "gone.pt"
    with pytest.raises(SystemExit) as err:
        main(["--config", "models/configs/tiny.json", "--synthetic", "2", "--out", str(tmp_path / "run"), "--steps", "0",
              "--set", f"train.init_from={missing}"])
    text = str(err.value)
    assert str(missing) in text and "does not exist" in text and f"git checkout <commit> -- {missing}" in text
    assert not (tmp_path / "run" / "last.pt").exists()

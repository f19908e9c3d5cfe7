"""models.prune: narrowing a GRU cascade keeps the units that carry the signal, weights sliced right."""
import json

import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.models.data import prepare, synthetic_clips  # noqa: E402
from gaip_mocap.models.prune import prune  # noqa: E402
from gaip_mocap.models.regressor import build_model  # noqa: E402
from gaip_mocap.models.export import main as export_main  # noqa: E402
from gaip_mocap.models.train import main  # noqa: E402

CFG = {"arch": "gaip", "hidden": 12, "dropout": 0.0}


def inputs(seed=0, b=3, t=40):
    clips = [prepare(c) for c in synthetic_clips(b, t, seed)]
    ori = torch.stack([torch.from_numpy(c["ori"][:t]) for c in clips]).float()
    acc = torch.stack([torch.from_numpy(c["acc"][:t]) for c in clips]).float()
    return ori, acc


@torch.no_grad()
def kill_units(model, dead):
    """Make units `dead` of every unit set of every stage carry exactly zero: stream units (the Linear
    before the GRUs and the residual head write 0) and GRU hidden units (candidate gate 0 -> h stays 0)."""
    for stage in (model.r_l, model.r_a, model.r_p):
        hid = stage.rnn.hidden_size
        stage.inp.weight[dead] = 0
        stage.inp.bias[dead] = 0
        stage.mid.weight[dead] = 0
        stage.mid.bias[dead] = 0
        for layer in (0, 1):
            for sfx in ("", "_reverse"):
                for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                    getattr(stage.rnn, f"{k}_l{layer}{sfx}")[2 * hid + dead] = 0


def test_pruning_away_dead_units_reproduces_the_wide_model_exactly():
    torch.manual_seed(0)
    src = build_model(CFG).eval()
    dead = torch.tensor([1, 4, 5, 9])
    kill_units(src, dead)
    ori, acc = inputs()
    narrow = prune(src, {**CFG, "hidden": 8}, *inputs(seed=1)).eval()
    assert narrow.r_p.rnn.hidden_size == 8
    with torch.no_grad():
        a, b = src(ori, acc), narrow(ori, acc)
    for key in ("leaf", "pos", "rot6d"):
        assert torch.allclose(a[key], b[key], atol=1e-5), key


def test_pruning_live_units_changes_the_output_and_keeping_all_is_the_identity():
    torch.manual_seed(0)
    src = build_model(CFG).eval()
    ori, acc = inputs()
    same = prune(src, CFG, ori, acc).eval()
    narrow = prune(src, {**CFG, "hidden": 8}, ori, acc).eval()
    with torch.no_grad():
        ref = src(ori, acc)["rot6d"]
        assert torch.equal(same(ori, acc)["rot6d"], ref)
        assert (narrow(ori, acc)["rot6d"] - ref).abs().max() > 1e-3
    with pytest.raises(ValueError, match="wider"):
        prune(src, {**CFG, "hidden": 16}, ori, acc)
    with pytest.raises(ValueError, match="acc_scale"):
        prune(src, {**CFG, "hidden": 8, "acc_scale": 0.5}, ori, acc)


def test_training_can_start_from_a_pruned_checkpoint(tmp_path):
    wide = tmp_path / "wide"
    assert main(["--config", "models/configs/tiny.json", "--synthetic", "3", "--out", str(wide)]) == 0
    cfg = json.loads(open("models/configs/tiny.json").read())
    cfg["name"] = "tiny_narrow"
    cfg["model"]["hidden"] = 10
    cfg["train"].update(pretrain_steps=0, joint_steps=4, init_prune_from=str(wide / "best.pt"))
    path = tmp_path / "narrow.json"
    path.write_text(json.dumps(cfg))
    out = tmp_path / "narrow"
    assert main(["--config", str(path), "--synthetic", "3", "--out", str(out)]) == 0
    st = torch.load(out / "last.pt", weights_only=False)
    assert st["step"] == 4 and st["model"]["r_p.rnn.weight_hh_l0"].shape == (30, 10)
    rows = (out / "train.csv").read_text().splitlines()[1:]
    assert rows and all(",joint," in r for r in rows)       # no pretraining phase: a fine-tune
    # the card records the whole recipe: the fine-tune's command and what it started from
    onnx = tmp_path / "narrow.onnx"
    assert export_main(["--checkpoint", str(out / "best.pt"), "--out", str(onnx), "--no-metrics"]) == 0
    card = json.loads(onnx.with_suffix(".json").read_text())
    start = card["training"]["starts_from"]
    assert start["checkpoint"] == str(wide / "best.pt") and start["hidden"] == 16
    assert start["command"].startswith("python -m models.train --config models/configs/tiny.json")
    assert card["training"]["config"]["model"]["hidden"] == 10

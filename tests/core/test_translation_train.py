"""Training and export of the translation network on synthetic motion (a smoke run: CI stays fast):
it learns, a killed run resumes to the same weights, the export passes the engine's checks."""
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.gaip_blender.engine import Engine  # noqa: E402
from gaip_mocap.gaip_blender.translation import TranslationModel  # noqa: E402
from gaip_mocap.models.data import synthetic_clips  # noqa: E402
from gaip_mocap.models.translation_data import Sampler, prepare  # noqa: E402
from gaip_mocap.models.translation_export import main as export_main  # noqa: E402
from gaip_mocap.models.translation_net import TranslationNet  # noqa: E402
from gaip_mocap.models.translation_train import main as train_main, step_losses  # noqa: E402

from onnx_fixture import tiny_model  # noqa: E402,F401

TINY = "models/configs/translation_tiny.json"


def test_targets_and_inputs_of_a_clip(tiny_model):  # noqa: F811
    clip = synthetic_clips(1, 120, 0)[0]
    p = prepare(clip, Engine(tiny_model[0], translation=False))
    assert p["joints"].shape == (120, 24, 3) and p["contact"].shape == (120, 2)
    np.testing.assert_allclose(p["velocity"][1:], np.diff(clip["joints"][:, 0], axis=0) * 60, atol=1e-4)


def test_the_network_fits_one_batch(tiny_model):  # noqa: F811
    torch.manual_seed(0)
    torch.set_num_threads(1)
    engine = Engine(tiny_model[0], translation=False)
    clips = [prepare(c, engine) for c in synthetic_clips(2, 96, 1)]
    batch = Sampler(clips, 64, 32, 2, 0).next()
    net = TranslationNet({"hidden": 16, "layers": 1, "dropout": 0.0})
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    tc = {"scales": [1, 4, 16]}
    with torch.no_grad():
        c0, v0 = step_losses(net, batch, tc, 0.0)
    for _ in range(80):
        lc, lv = step_losses(net, batch, tc, 0.0)
        opt.zero_grad()
        (lc + lv).backward()
        opt.step()
    assert float(lv) < float(v0) / 3 and float(lc) < float(c0)


def _weights(folder):
    st = torch.load(folder / "last.pt", weights_only=False)
    return st["step"], st["model"]


def test_a_killed_run_resumes_to_the_same_weights_and_exports(tiny_model, tmp_path):  # noqa: F811
    pose = str(tiny_model[0])
    a, b = tmp_path / "a", tmp_path / "b"
    common = ["--config", TINY, "--synthetic", "2", "--pose-model", pose]
    assert train_main(common + ["--out", str(a)]) == 0
    assert train_main(common + ["--out", str(b), "--steps", "5"]) == 0
    assert _weights(b)[0] == 5
    assert train_main(common + ["--out", str(b)]) == 0
    (sa, wa), (sb, wb) = _weights(a), _weights(b)
    assert sa == sb == 8
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    assert json.loads((b / "run.json").read_text())["pose_model"] == pose

    out = tmp_path / "export" / "translation.onnx"
    assert export_main(["--checkpoint", str(a / "best.pt"), "--out", str(out), "--no-metrics", "--no-link"]) == 0
    model = TranslationModel(out)
    card = model.card
    assert card["kind"] == "translation" and card["training"]["steps"] == 8
    assert card["training"]["command"].startswith("python -m models.translation_train")
    assert max(card["export"]["parity_max_abs_diff"].values()) < 1e-4
    # --card-only: the same bytes, a new fusion, the training record carried over
    before = out.read_bytes()
    assert export_main(["--card-only", "--out", str(out), "--version", "9.9.9", "--foot-weight", "0.9",
                        "--stride-gain", "1.02", "--fusion-anchor", "1", "--zupt-strength", "0.5",
                        "--no-metrics", "--no-link"]) == 0
    again = TranslationModel(out)
    assert out.read_bytes() == before and again.card["sha256"] == card["sha256"]
    assert again.card["version"] == "9.9.9" and again.card["training"] == card["training"]
    assert (again.foot_weight, again.stride_gain) == (0.9, 1.02) and again.card["fusion"]["chosen_with_anchor"] == 1
    assert again.zupt_strength == 0.5 and model.zupt_strength == 0.0   # left out of a card: off
    assert again.card["export"]["card_rewritten_from"] == card["version"]
    assert again.card["export"]["command"].startswith("python -m models.translation_export --card-only")
    out.write_bytes(before[:-8] + b"tampered")          # a graph that is not the card's: refused
    with pytest.raises(SystemExit, match="sha256"):
        export_main(["--card-only", "--out", str(out), "--no-metrics", "--no-link"])


def test_train_split_takes_groups_and_lists_as_the_pose_model_does(tiny_model, tmp_path):  # noqa: F811
    from gaip_mocap.models.translation_data import load_splits
    from test_corpus import FILES, build
    root = tmp_path / "mocap"
    for i, rel in enumerate(FILES):
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"{i} {60 + 7 * i}")
    build(root, tmp_path / "cache")
    engine = Engine(tiny_model[0], translation=False)
    plain, val, _ = load_splits(tmp_path / "cache", engine, mirror=False)
    more, val2, _ = load_splits(tmp_path / "cache", engine, mirror=False, train_split=["train", "crosslab_select"])
    assert {c["file"] for c in more} - {c["file"] for c in plain} == {"hdm05/1/HDM_bd_depositFloorR_001_120.amc"}
    assert [c["file"] for c in val] == [c["file"] for c in val2]
    assert all("hdm05" not in c["file"] for c in plain)


def test_card_splits_add_the_unseen_actors_when_one_was_trained_on(tmp_path):
    from gaip_mocap.models.translation_export import metric_splits
    (tmp_path / "manifest.json").write_text(json.dumps({"version": 1, "clips": [
        {"id": "a", "split": "train", "subject": "cmu:2"}, {"id": "b", "split": "crosslab", "subject": "hdm05:bd"},
        {"id": "c", "split": "crosslab", "subject": "hdm05:bk"}]}))
    plain = metric_splits({"data": {}}, tmp_path)
    assert plain == ("val", "holdout", "crosslab")
    assert metric_splits({"data": {"train_split": ["train", "crosslab_select"]}}, tmp_path) == plain + ("crosslab_report",)

"""The shipped translation graph: named by the shipped pose card, verified (sha256, I/O contract), its
card records how it was trained, fused and scored, and the engine uses it by default."""
import json

from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.model_card import DEFAULT_MODEL, sha256_file
from gaip_mocap.gaip_blender.translation import TranslationModel, translation_path


def test_the_shipped_pose_card_names_a_verified_translation_graph():
    pose_card = json.loads(DEFAULT_MODEL.with_suffix(".json").read_text())
    path = translation_path(pose_card, DEFAULT_MODEL.with_suffix(".json"))
    assert path is not None and path.name == "translation.onnx"
    model = TranslationModel(path)
    assert pose_card["translation"]["sha256"] == sha256_file(path) == model.card["sha256"]
    card = model.card
    assert card["kind"] == "translation" and card["training"]["command"].startswith("python -m models.translation_train")
    assert card["training"]["pose_model"]["sha256"] == pose_card["sha256"]      # trained on these joints
    assert 0 < model.foot_weight <= 1 and model.low < model.high
    assert set(card["metrics"]) >= {"val", "holdout", "crosslab"}
    # what the pose model whose joints it reads was trained on, split by split, beside its own
    assert card["metrics"]["pose_trained_on"]["holdout"] is True
    assert card["metrics"]["pose_trained_on"]["crosslab"] == pose_card["metrics_crosslab"]["trained_on"]
    assert Engine().translation.path == path

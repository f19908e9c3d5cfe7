"""A tiny translation graph (models/translation_net.py, random seeded weights) beside a copy of a pose
model, its card naming it: what tests use for the translation path without the shipped files.

export_tiny_pair(folder, pose_onnx, pose_card) -> (pose onnx, pose card, translation onnx) in folder.
"""
import shutil
import warnings
from pathlib import Path

from gaip_mocap.gaip_blender.model_card import write_card
from gaip_mocap.gaip_blender.root_motion import DEFAULT_HIGH, DEFAULT_LOW


def export_tiny_translation(path, hidden=8, seed=0):
    import torch

    from gaip_mocap.models.translation_export import export_onnx
    from gaip_mocap.models.translation_graph import LeanTranslationGraph
    from gaip_mocap.models.translation_net import TranslationGraph, TranslationNet
    torch.manual_seed(seed)
    graph = TranslationGraph(TranslationNet({"hidden": hidden, "layers": 1, "dropout": 0.0})).eval()
    with warnings.catch_warnings():  # the legacy exporter's deprecation and GRU tracer warnings
        warnings.simplefilter("ignore")
        export_onnx(LeanTranslationGraph(graph.net).eval(), path)  # the shipped form
    write_card(path, version=f"test-translation-h{hidden}-s{seed}", name="translation", kind="translation",
               fusion={"low": DEFAULT_LOW, "high": DEFAULT_HIGH})
    return Path(path), graph


def export_tiny_pair(folder, pose_onnx, pose_card, hidden=8, seed=0):
    from gaip_mocap.models.translation_export import link_pose_card
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    onnx_path, card_path = folder / "pose.onnx", folder / "pose.json"
    shutil.copyfile(pose_onnx, onnx_path)
    shutil.copyfile(pose_card, card_path)
    translation, _ = export_tiny_translation(folder / "translation.onnx", hidden, seed)
    link_pose_card(card_path, translation)
    return onnx_path, card_path, translation

"""The translation graph (models/translation.onnx + card models/translation.json), verified like the
pose graph, and where a pose model's card says which one belongs to it.

A pose card names its translation graph with `"translation": {"onnx_file": "translation.onnx"}` (a
path relative to the card's folder). A card without that key has no translation: takes bake in place
(`find_translation` returns None and a note saying so). The translation card's own `fusion` block holds
the fusion settings of gaip_blender.root_motion (`low`, `high`, `foot_weight`, `stride_gain`, 1 when absent, and
`zupt_strength`, gaip_blender.stride_scale's strength, 0 (off) when absent, with its `zupt_gain`, 1 when absent,
`zupt_max_miss`, m/s, no gate when absent, `zupt_horizon_s`, how far from a frame the cycles it is scaled
by may lie offline, stride_scale.HORIZON_S when absent, and `zupt_online`, whether online solves and the live stream
scale too, from the cycles already known, gaip_blender.stride_stream; false when absent), `level_strength`,
gaip_blender.step_level's strength, 0 (off) when absent, with its `level_max_step_m`,
step_level.DEFAULT_MAX_STEP_M when absent, and
`joints_sigma`: the Gaussian, in frames, that the pose graph's joints are smoothed with along time before
they reach this graph (0 or absent: as they are). The network learnt its contacts from joints solved from clean sensors; under real
sensor noise the pose graph's joints jitter from frame to frame, and the contact head, which reads their
velocities, loses the ground (docs/results.md, "Contacts under sensor noise"). `root_sigma`: the Gaussian,
in frames, that an offline solve smooths the fused root with before the foot lock (0 or absent: off;
gaip_blender.engine).

Graph I/O (docs/dev-interfaces.md, "Translation graph"): inputs ori (B,T,6,3,3), acc (B,T,6,3) as the
pose graph takes them and joints (B,T,24,3), the pose graph's `joints` output for the same frames;
outputs contact (B,T,2) foot contact probabilities (left, right) and velocity (B,T,3) root velocity in
m/s, SMPL world frame.
"""
from pathlib import Path

import numpy as np

from .errors import ModelError
from .model_card import default_card_path, verify_model
from .output_smoothing import check_sigma, smooth_along_time
from .root_motion import DEFAULT_FOOT_WEIGHT, DEFAULT_HIGH, DEFAULT_LOW, DEFAULT_STRIDE_GAIN
from .step_level import DEFAULT_MAX_STEP_M
from .step_level import check_max_step as check_level_max_step
from .step_level import check_strength as check_level_strength
from .stride_scale import HORIZON_S as ZUPT_HORIZON_S
from .stride_scale import check_gain as check_zupt_gain
from .stride_scale import check_horizon as check_zupt_horizon
from .stride_scale import check_max_miss as check_zupt_max_miss
from .stride_scale import check_strength as check_zupt_strength

CONTRACT_INPUTS = {"ori": ("float32", (None, None, 6, 3, 3)), "acc": ("float32", (None, None, 6, 3)),
                   "joints": ("float32", (None, None, 24, 3))}
CONTRACT_OUTPUTS = {"contact": ("float32", (None, None, 2)), "velocity": ("float32", (None, None, 3))}
CONTRACT = (CONTRACT_INPUTS, CONTRACT_OUTPUTS, tuple(CONTRACT_OUTPUTS))
CARD_KEY = "translation"
MAX_SIGMA = 5.0  # frames (joints_sigma, root_sigma): past 5/3 the taps are cut at the online window's future
NO_TRANSLATION = "has no translation model: takes are baked in place (the root stays at its rest position)"
NO_JOINTS = "has no joints output, which the translation model needs: takes are baked in place"


def check_fusion_sigma(value):
    """A card's joints_sigma or root_sigma (frames): output_smoothing.check_sigma, at most MAX_SIGMA."""
    sigma = check_sigma(value)
    if sigma > MAX_SIGMA:
        raise ValueError(f"must be at most {MAX_SIGMA:g} frames, got {sigma:g}")
    return sigma


class TranslationModel:
    """A verified translation graph. run(ori, acc, joints) -> (contact, velocity), batched windows."""

    def __init__(self, model_path, card_path=None, threads=1):
        self.path = Path(model_path)
        self.card, self.session = verify_model(self.path, card_path, threads, contract=CONTRACT)
        fusion = self.card.get("fusion") or {}
        self.low = float(fusion.get("low", DEFAULT_LOW))
        self.high = float(fusion.get("high", DEFAULT_HIGH))
        self.foot_weight = float(fusion.get("foot_weight", DEFAULT_FOOT_WEIGHT))
        self.stride_gain = float(fusion.get("stride_gain", DEFAULT_STRIDE_GAIN))
        if not (0.0 <= self.low < self.high <= 1.0 and 0.0 <= self.foot_weight <= 1.0):
            raise ModelError(f"translation card of {self.path}: fusion needs 0 <= low < high <= 1 and "
                             f"0 <= foot_weight <= 1, got {self.low}, {self.high}, {self.foot_weight}")
        if not 0.5 <= self.stride_gain <= 2.0:
            raise ModelError(f"translation card of {self.path}: fusion.stride_gain must be within 0.5 .. 2, "
                             f"got {self.stride_gain}")
        for key, check, default in (("zupt_strength", check_zupt_strength, 0.0), ("zupt_gain", check_zupt_gain, 1.0),
                                    ("zupt_max_miss", check_zupt_max_miss, None),
                                    ("zupt_horizon_s", check_zupt_horizon, ZUPT_HORIZON_S),
                                    ("level_strength", check_level_strength, 0.0),
                                    ("level_max_step_m", check_level_max_step, DEFAULT_MAX_STEP_M)):
            try:
                setattr(self, key, check(fusion.get(key, default)))
            except ValueError as err:
                raise ModelError(f"translation card of {self.path}: fusion.{key}: {err}") from None
        online = fusion.get("zupt_online", False)
        if not isinstance(online, bool):
            raise ModelError(f"translation card of {self.path}: fusion.zupt_online must be true or false, "
                             f"got {online!r}")
        self.zupt_online = online
        for key in ("joints_sigma", "root_sigma"):   # frames; 0 when absent
            try:
                setattr(self, key, check_fusion_sigma(fusion.get(key, 0.0)))
            except (TypeError, ValueError) as err:
                raise ModelError(f"translation card of {self.path}: fusion.{key}: {err}") from None
        self.fps = float(self.card.get("fps", 60))

    def run(self, ori, acc, joints):
        """ori (B,T,6,3,3), acc (B,T,6,3), joints (B,T,24,3) float32 -> (contact (B,T,2), velocity (B,T,3)).
        The joints are smoothed along T by joints_sigma first (each window on its own: a live window and the
        same window of a take solved online get the same input)."""
        if self.joints_sigma:
            joints = np.moveaxis(smooth_along_time(np.moveaxis(np.asarray(joints), 1, 0), self.joints_sigma), 0, 1)
        contact, velocity = self.session.run(["contact", "velocity"], {
            "ori": ori, "acc": acc, "joints": np.ascontiguousarray(joints, dtype=np.float32)})
        return contact, velocity


def translation_path(pose_card, pose_card_path):
    """The translation .onnx a pose card names, or None."""
    entry = pose_card.get(CARD_KEY)
    if not entry:
        return None
    name = entry.get("onnx_file") if isinstance(entry, dict) else entry
    if not isinstance(name, str) or not name:
        raise ModelError(f"model card {pose_card_path}: {CARD_KEY!r} must name an .onnx file "
                         "(\"translation\": {\"onnx_file\": \"translation.onnx\"})")
    return Path(pose_card_path).parent / name


def find_translation(pose_card, pose_card_path, has_joints, threads=1, override=None):
    """(TranslationModel | None, note): the translation graph for a pose model. override: a path to
    use instead of the card's. A named graph that fails its checks raises ModelError (never a silent
    bake in place); none named gives None and the note to tell the user once."""
    path = Path(override) if override is not None else translation_path(pose_card, pose_card_path)
    if path is None:
        return None, f"model {Path(pose_card_path).with_suffix('.onnx').name} {NO_TRANSLATION}"
    if not has_joints:
        return None, f"model {Path(pose_card_path).with_suffix('.onnx').name} {NO_JOINTS}"
    model = TranslationModel(path, default_card_path(path), threads)
    linked = pose_card.get(CARD_KEY, {}).get("sha256") if isinstance(pose_card.get(CARD_KEY), dict) else None
    if override is None and linked and str(linked).lower() != str(model.card["sha256"]).lower():
        raise ModelError(f"model card {pose_card_path} names {path.name} with sha256 {str(linked)[:12]}..., but "
                         f"that graph's card says {str(model.card['sha256'])[:12]}...: link the translation graph "
                         "again (python -m models.translation_export ... links it) or restore the shipped files.")
    return model, ""

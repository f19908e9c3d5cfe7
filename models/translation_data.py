"""Training data of the translation network: corpus clips, the pose model's joints on them, targets.

Per clip (float32): ori (T,6,3,3), acc (T,6,3) as in the cache; joints (T,24,3) = what the pose model
(models/gaip.onnx through gaip_blender.engine, offline) makes of the clip's IMUs, the input the
translation graph gets at run time; contact (T,2) and velocity (T,3) m/s from the clip's ground truth
(mocap_data.root_truth); true_joints (T,24,3) world positions (for validation).
HOLDOUT_PREFIXES: clips left out of translation training and scored separately (the pose model did
train on them).
"""
import numpy as np
import torch

from gaip_mocap.gaip_blender import sensor_anchor
from gaip_mocap.gaip_blender.fk import root_relative_joints
from gaip_mocap.mocap_data.root_truth import foot_contacts, root_velocity

from .data import WindowSampler, read_cache, synthetic_clips

FPS = 60.0
HOLDOUT_PREFIXES = ("cmu-expmap/test/",)
KEYS = ("ori", "acc", "joints", "contact", "velocity")


def is_holdout(clip):
    return str(clip.get("file", "")).startswith(HOLDOUT_PREFIXES)


def prepare(clip, engine, keep_pose=False, anchor=0.0):
    """Corpus clip dict -> the arrays of the module doc (engine: gaip_blender.engine.Engine, the graph's
    own output: smooth and anchor 0); keep_pose adds the solved pose ("pose") and the true one
    ("true_pose"), for the foot lock (translation_fusion). anchor > 0: the pose is sensor-anchored
    (gaip_blender.sensor_anchor) and "fuse_joints" holds its joints, which the engine fuses the root from
    when it anchors; "joints" stays the graph's, the translation graph's input."""
    ori = np.ascontiguousarray(clip["ori"], dtype=np.float32)
    acc = np.ascontiguousarray(clip["acc"], dtype=np.float32)
    sol = engine.solve(ori, acc, mode="offline")
    true = np.asarray(clip["joints"], dtype=np.float64)
    out = {"ori": ori, "acc": acc, "joints": sol.joints,
           "contact": foot_contacts(true, FPS), "velocity": root_velocity(true, FPS), "true_joints": true}
    pose = sol.pose
    if anchor:
        pose = sensor_anchor.anchor(pose, ori, anchor)
        out["fuse_joints"] = root_relative_joints(pose)
    if keep_pose:
        out.update(pose=pose, true_pose=clip["pose"])
    out = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}
    out.update(id=clip.get("id", "?"), file=clip.get("file", ""), source=clip.get("source", ""))
    return out


def load_splits(cache, engine, mirror=True, synthetic=0, seed=0, train_split="train"):
    """(train, val, holdout) lists of prepared clips. train_split: a split, group or subject id, or a
    list of them (as the pose model's data.train_split); its HOLDOUT_PREFIXES clips become holdout."""
    if synthetic:
        train = synthetic_clips(synthetic, 240, seed)
        val = synthetic_clips(max(1, synthetic // 2), 240, seed + 1000)
        return [prepare(c, engine) for c in train], [prepare(c, engine) for c in val], []
    train_all = read_cache(cache, train_split, mirror=mirror)
    train = [prepare(c, engine) for c in train_all if not is_holdout(c)]
    holdout = [prepare(c, engine) for c in train_all if is_holdout(c) and not c.get("mirrored")]
    val = [prepare(c, engine) for c in read_cache(cache, "val", mirror=False)]
    return train, val, holdout


class Sampler(WindowSampler):
    """models.data.WindowSampler (shuffled, resumable) handing out this module's arrays."""

    def next(self, batch=None, window=None):
        batch = batch or self.batch
        window = window or self.window
        if self.pos + batch > len(self.order):
            self.epoch, self.pos = self.epoch + 1, 0
            self._perm()
        pick = [self.index[i] for i in self.order[self.pos:self.pos + batch]]
        self.pos += batch
        out = {}
        for k in KEYS:
            parts = []
            for c, s in pick:
                arr = self.clips[c][k]
                start = min(s, len(arr) - window)  # a shorter window inside the sampled one
                parts.append(arr[start:start + window])
            out[k] = torch.from_numpy(np.stack(parts))
        return out

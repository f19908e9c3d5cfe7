"""Inference engine: runs the verified ONNX model with onnxruntime (no torch), offline or online.

Offline: the whole take through the bidirectional graph. A take of up to `chunk + 2 * context` frames
is one window. A longer one is cut into n = ceil(frames / chunk) windows of one common length, core
(= ceil(frames / n) <= chunk) + 2 * context frames, that overlap by `context` frames each side; only each
window's core frames are kept, so every kept frame sees at least `context` frames of real context on
both sides (or the true end of the take), and the redundant work stays 2 * context / core. Windows run
`batch` at a time: memory stays bounded (batch * window frames per call) and a batch of >= 2 runs the
GRUs faster per frame than one long sequence. Settings: the model card's `inference` block, else the
defaults here, which keep the shipped model's chunked result within 0.01-0.02 deg mean joint angle of
the whole-take result (the trained GRUs remember ~100 frames; `python -m devtools.engine_check`).
Online: the protocol in online_protocol (26-frame window, output at index 20), either over a whole take
(`solve_online`, windows batched) or live (`stream()`, one session.run per pushed frame).
Input goes through sample_fill first: invalid samples are held and flagged, never fed to the model.
"""
from dataclasses import dataclass

import numpy as np

from . import online_protocol as op
from .errors import InputError
from .model_card import verify_model
from .sample_fill import SampleHolder, fill_invalid

DEFAULT_CHUNK = 2048
DEFAULT_CONTEXT = 128
DEFAULT_BATCH = 4
ONLINE_BATCH = 256


@dataclass
class Solution:
    pose: np.ndarray  # (T,24,3,3) float32 SMPL local rotations
    joints: object  # (T,24,3) float32 root-relative positions, or None if the graph has no such output
    filled: np.ndarray  # (T,6) bool: samples replaced by the invalid-sample rule


def chunk_plan(num_frames, chunk, context):
    """List of (window_start, core_start, core_stop): windows of one length, core + 2 * context, whose
    cores (at most `chunk` frames, as equal as possible) tile the take. A take that fits one window
    (num_frames <= chunk + 2 * context) is one window of its own length."""
    if num_frames <= chunk + 2 * context:
        return [(0, 0, num_frames)]
    count = -(-num_frames // chunk)
    core = -(-num_frames // count)
    width = core + 2 * context
    plan = []
    for c0 in range(0, num_frames, core):
        start = min(max(c0 - context, 0), num_frames - width)
        plan.append((start, c0, min(c0 + core, num_frames)))
    return plan


class Engine:
    def __init__(self, model_path=None, card_path=None, threads=1, chunk=None, context=None, batch=None):
        self.card, self.session = verify_model(model_path, card_path, threads)
        tuning = self.card.get("inference") or {}
        self.chunk = int(chunk or tuning.get("chunk", DEFAULT_CHUNK))
        self.context = int(context if context is not None else tuning.get("context", DEFAULT_CONTEXT))
        self.batch = int(batch or tuning.get("batch", DEFAULT_BATCH))
        if self.chunk < 1 or self.context < 0 or self.batch < 1:
            raise ValueError("chunk and batch must be >= 1 and context >= 0")
        self.fps = float(self.card.get("fps", 60))
        outputs = [o.name for o in self.session.get_outputs()]
        self.output_names = ["pose"] + (["joints"] if "joints" in outputs else [])

    # -- raw graph calls -------------------------------------------------------------------------
    def run_windows(self, ori, acc):
        """ori (B,T,6,3,3), acc (B,T,6,3) float32 -> (pose (B,T,24,3,3), joints or None)."""
        out = self.session.run(self.output_names, {"ori": ori, "acc": acc})
        return out[0], (out[1] if len(out) > 1 else None)

    # -- whole takes -----------------------------------------------------------------------------
    def solve(self, ori, acc, valid=None, mode="offline", source=None):
        """source: file name for error messages."""
        ori, acc, filled = self._prepare(ori, acc, valid, source)
        if mode == "offline":
            pose, joints = self._offline(ori, acc)
        elif mode == "online":
            pose, joints = self._online(ori, acc)
        else:
            raise ValueError(f"mode must be 'offline' or 'online', not {mode!r}")
        return Solution(pose, joints, filled)

    def solve_offline(self, ori, acc, valid=None):
        return self.solve(ori, acc, valid, "offline").pose

    def solve_online(self, ori, acc, valid=None):
        return self.solve(ori, acc, valid, "online").pose

    def stream(self):
        return OnlineStream(self)

    def _prepare(self, ori, acc, valid, source=None):
        ori = np.asarray(ori)
        acc = np.asarray(acc)
        if ori.ndim != 4 or ori.shape[1:] != (6, 3, 3) or acc.shape != ori.shape[:2] + (3,):
            raise InputError(f"expected ori (T,6,3,3) and acc (T,6,3), got {ori.shape} and {acc.shape}",
                             path=source)
        res = fill_invalid(ori, acc, valid, source, dtype=np.float32)
        return np.ascontiguousarray(res.ori), np.ascontiguousarray(res.acc), res.filled

    def _alloc(self, num):
        pose = np.empty((num, 24, 3, 3), np.float32)
        joints = np.empty((num, 24, 3), np.float32) if len(self.output_names) > 1 else None
        return pose, joints

    def _offline(self, ori, acc):
        num = ori.shape[0]
        plan = chunk_plan(num, self.chunk, self.context)
        if len(plan) == 1:
            pose, joints = self.run_windows(ori[None], acc[None])
            return pose[0], (joints[0] if joints is not None else None)
        width = plan[0][2] - plan[0][1] + 2 * self.context
        pose, joints = self._alloc(num)
        offsets = np.arange(width)
        for b in range(0, len(plan), self.batch):
            group = plan[b:b + self.batch]
            idx = np.array([s for s, _, _ in group])[:, None] + offsets[None, :]
            p, j = self.run_windows(ori[idx], acc[idx])
            for k, (start, c0, c1) in enumerate(group):
                pose[c0:c1] = p[k, c0 - start:c1 - start]
                if joints is not None:
                    joints[c0:c1] = j[k, c0 - start:c1 - start]
        return pose, joints

    def _online(self, ori, acc):
        num = ori.shape[0]
        pose, joints = self._alloc(num)
        for start in range(0, num, ONLINE_BATCH):
            stop = min(start + ONLINE_BATCH, num)
            idx = op.all_window_indices(num, start, stop)
            p, j = self.run_windows(ori[idx], acc[idx])
            pose[start:stop] = p[:, op.OUTPUT_INDEX]
            if joints is not None:
                joints[start:stop] = j[:, op.OUTPUT_INDEX]
        return pose, joints


class OnlineStream:
    """Live inference: push one frame, get the pose of the frame LATENCY (5) frames earlier.

    The 26-frame window lives in a buffer of twice its length; every frame is written at two places so
    the current window is always one contiguous slice, handed to onnxruntime without copying.
    """

    def __init__(self, engine):
        self.engine = engine
        self.holder = SampleHolder()
        w = op.WINDOW
        self._ori = np.zeros((1, 2 * w, 6, 3, 3), np.float32)
        self._acc = np.zeros((1, 2 * w, 6, 3), np.float32)
        self._pos = 0  # slot of the newest frame in the first half
        self.pushed = 0  # frames entered into the window
        self.skipped = 0  # frames dropped before every sensor had been valid once
        self.filled = self.holder.filled  # (6,) sensors held in the last pushed frame
        self.last_frame = None  # index of the frame (counting every push() call) of the last pose returned
        self.last_joints = None

    def _write(self, ori, acc):
        w = op.WINDOW
        if self.pushed == 0:
            self._ori[0, :] = ori  # the first frame repeated into the past (online protocol)
            self._acc[0, :] = acc
            self._pos = w - 1
        else:
            self._pos = (self._pos + 1) % w
            for slot in (self._pos, self._pos + w):
                self._ori[0, slot] = ori
                self._acc[0, slot] = acc

    def _evaluate(self):
        start = self._pos + 1  # oldest frame of the window
        pose, joints = self.engine.run_windows(self._ori[:, start:start + op.WINDOW],
                                               self._acc[:, start:start + op.WINDOW])
        self.last_joints = joints[0, op.OUTPUT_INDEX] if joints is not None else None
        return pose[0, op.OUTPUT_INDEX]

    def push(self, ori_t, acc_t, valid_t=None):
        """Enter one frame (ori (6,3,3), acc (6,3)); returns the pose (24,3,3) of frame t-5, or None."""
        ori, acc = self.holder.apply(ori_t, acc_t, valid_t)
        if not self.holder.ready:
            self.skipped += 1
            return None
        self._write(ori, acc)
        self.pushed += 1
        if self.pushed - 1 - op.LATENCY < 0:
            return None
        self.last_frame = self.skipped + self.pushed - 1 - op.LATENCY
        return self._evaluate()

    def flush(self):
        """End of take: poses of the frames still waiting, the last frame repeated into the future."""
        if self.pushed == 0:
            return []
        total = self.pushed
        first = max(0, total - op.LATENCY)
        last_ori = self._ori[0, self._pos].copy()
        last_acc = self._acc[0, self._pos].copy()
        out = []
        for t in range(total, total + op.LATENCY):
            self._write(last_ori, last_acc)
            frame = t - op.LATENCY
            if frame >= first:
                self.last_frame = self.skipped + frame
                out.append(self._evaluate())
        self.pushed = 0  # the stream is finished; a new push starts a new take
        self.skipped = 0
        self.holder = SampleHolder()
        self.filled = self.holder.filled
        return out

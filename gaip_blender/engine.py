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
(`solve_online`, windows batched) or live (`stream()`, one session.run per pushed frame). By default each
frame's output is the online_blend of the five windows that already hold it (no extra graph call, no extra
latency); `online_blend=False` reads index 20 alone.
Output smoothing (gaip_blender.output_smoothing, `smooth` = sigma in frames, default DEFAULT_SIGMA, 0 off):
a short Gaussian over time on the pose handed out, centred offline; online its future taps come from the
newest window, so it adds no latency either. Whenever the pose handed out is not the graph's own (blended
or smoothed), the joints handed out are its forward kinematics (fk.root_relative_joints), so the keyed
pose and the joints the root is planted with never disagree.
Sensor anchoring (gaip_blender.sensor_anchor, `anchor` = strength 0..1, default DEFAULT_STRENGTH, 0 off):
each sensor bone (forearms, lower legs, head) turns towards its measured orientation, before the blend and
the smoothing; offline over the whole take, online one window at a time (so the live stream anchors as a
take solved online does). With anchoring on, the root fusion's joints are the anchored pose's (offline) or
each window's anchored index-20 row's (online): the shins then swing as their sensors say, and the root
travels further per step (docs/results.md, "Sensor anchoring").
Mirror mean (gaip_blender.mirror_mean, `mirror`, on by default, offline only): every offline window also runs
mirrored (x -> -x, left and right sensors swapped) in the same graph call, and the pose handed on is the
mean of the solve and the mirrored solve mirrored back, before anchoring and smoothing; the translation
graph's contacts and velocity are the mean of both passes' likewise. Twice the graph's work, for a pose
better on every figure in view (docs/results.md, "Mirror mean"). Online solves and the live stream keep one
pass: a second graph call per push would not fit the live budget.
Input goes through sample_fill first: invalid samples are held and flagged, never fed to the model.
Root translation: when the model card names a translation graph (gaip_blender.translation), each pose
window's `joints` go through it in the same windows (offline the same chunks, online the same 26-frame
window), and gaip_blender.root_motion fuses its contacts and velocity into `Solution.trans`; otherwise
`trans` is None and `translation_note` says why. With a root translation the foot lock (gaip_blender.foot_lock,
`foot_lock`, on by default) then keeps each foot the contact head puts on the ground where it landed, by
IK of hip and knee; it decides from the present and the past only, so a take and the live stream lock alike.
Before the lock, when the translation card sets `fusion.zupt_strength`, an offline solve scales the root's
horizontal travel to the strides the shank sensors measure (gaip_blender.stride_scale); when the card also
sets `fusion.zupt_online`, an online solve and the live stream do it from the cycles already over
(gaip_blender.stride_stream, frame by frame). When the card sets `fusion.level_strength`,
gaip_blender.step_level then takes the small height steps between footsteps out of the root (offline from
whole stances, online and live from the stances already known). Then, offline, when the card sets `fusion.root_sigma`, the root
is smoothed along time by that Gaussian (output_smoothing.smooth_along_time, in float64; the foot lock
after it keeps the planted feet on their spots). Live, the smoothing would need frames that have not
arrived, so online solves keep the root unsmoothed.
"""
from dataclasses import dataclass

import numpy as np

from . import foot_lock as fl
from . import mirror_mean
from . import online_protocol as op
from . import sensor_anchor
from . import step_level, stride_scale, stride_stream
from .online_blend import StreamBlend, TakeBlend
from .output_smoothing import DEFAULT_SIGMA, StreamSmooth, TakeSmooth, check_sigma, smooth_along_time, smooth_take
from . import root_motion
from .errors import InputError, ModelError
from .fk import root_relative_joints
from .model_card import DEFAULT_MODEL, default_card_path, verify_model
from .sample_fill import SampleHolder, fill_invalid
from .translation import find_translation

DEFAULT_CHUNK = 2048
DEFAULT_CONTEXT = 128
DEFAULT_BATCH = 4
ONLINE_BATCH = 256
DEFAULT_MIRROR = True


@dataclass
class Solution:
    pose: np.ndarray  # (T,24,3,3) float32 SMPL local rotations
    joints: object  # (T,24,3) float32 root-relative positions, or None if the graph has no such output
    filled: np.ndarray  # (T,6) bool: samples replaced by the invalid-sample rule
    trans: object = None  # (T,3) float64 SMPL root translation (pelvis = REST_OFFSETS[0] + trans), or None
    contact: object = None  # (T,2) float32 foot contact probabilities (left, right), or None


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
    def __init__(self, model_path=None, card_path=None, threads=1, chunk=None, context=None, batch=None,
                 translation=True, online_blend=True, smooth=None, foot_lock=True, anchor=None, mirror=None):
        """translation: True = the translation graph the card names (none named: in place, see
        translation_note), False = none, or the path of a translation .onnx to use instead.
        online_blend: online output = the blend of the windows holding a frame (online_blend), else the
        window read at index 20 alone. smooth: output smoothing sigma in frames (None: DEFAULT_SIGMA;
        0: off, the network's own output). foot_lock: lock planted feet by leg IK when there is a root
        translation (gaip_blender.foot_lock); False keys the legs as the pose gives them. anchor: sensor
        anchoring strength (None: sensor_anchor.DEFAULT_STRENGTH; 0: off, the network's own sensor bones).
        mirror: offline solves average the take's solve with its mirror image's (gaip_blender.mirror_mean;
        None: the card's inference.mirror, else DEFAULT_MIRROR); online solves and the live stream never do."""
        self.online_blend = bool(online_blend)
        self.anchor = sensor_anchor.DEFAULT_STRENGTH if anchor is None else sensor_anchor.check_strength(anchor)
        self.foot_lock = bool(foot_lock)
        self.smooth = DEFAULT_SIGMA if smooth is None else check_sigma(smooth)
        self.card, self.session = verify_model(model_path, card_path, threads)
        tuning = self.card.get("inference") or {}
        self.chunk = int(chunk or tuning.get("chunk", DEFAULT_CHUNK))
        self.context = int(context if context is not None else tuning.get("context", DEFAULT_CONTEXT))
        self.batch = int(batch or tuning.get("batch", DEFAULT_BATCH))
        if mirror is None:   # the card may turn it off for a model not trained on mirrored motion
            mirror = tuning.get("mirror", DEFAULT_MIRROR)
            if not isinstance(mirror, bool):
                raise ModelError(f"model card {card_path or default_card_path(model_path or DEFAULT_MODEL)}: "
                                 f"inference.mirror must be true or false, not {mirror!r}")
        self.mirror = bool(mirror)
        if self.chunk < 1 or self.context < 0 or self.batch < 1:
            raise ValueError("chunk and batch must be >= 1 and context >= 0")
        self.fps = float(self.card.get("fps", 60))
        outputs = [o.name for o in self.session.get_outputs()]
        self.output_names = ["pose"] + (["joints"] if "joints" in outputs else [])
        self.translation, self.translation_note = None, "translation off"
        if translation:
            card_file = card_path or default_card_path(model_path or DEFAULT_MODEL)
            self.translation, self.translation_note = find_translation(
                self.card, card_file, len(self.output_names) > 1, threads,
                None if translation is True else translation)

    # -- raw graph calls -------------------------------------------------------------------------
    def run_windows(self, ori, acc):
        """ori (B,T,6,3,3), acc (B,T,6,3) float32 -> (pose (B,T,24,3,3), joints or None)."""
        out = self.session.run(self.output_names, {"ori": ori, "acc": acc})
        return out[0], (out[1] if len(out) > 1 else None)

    # -- whole takes -----------------------------------------------------------------------------
    def solve(self, ori, acc, valid=None, mode="offline", source=None, translation=True, floor=False,
              joints=True):
        """source: file name for error messages. translation=False skips the root translation (trans
        None); floor=True keeps the feet at or above the rest pose's floor (root_motion); joints=False
        leaves Solution.joints None (the pose alone: no forward kinematics spent on joints nobody reads)."""
        ori, acc, filled = self._prepare(ori, acc, valid, source)
        tm = self.translation if translation else None
        if mode not in ("offline", "online"):
            raise ValueError(f"mode must be 'offline' or 'online', not {mode!r}")
        if mode == "offline":
            pose, graph_joints, contact, velocity = self._offline(ori, acc, tm)
            own = not self.smooth and not self.anchor and not self.mirror
            pose = sensor_anchor.anchor(pose, ori, self.anchor)
            if tm is not None and self.anchor and graph_joints is not None:
                graph_joints = _keyed_joints(pose, graph_joints)   # the root is fused from the anchored feet
            if self.smooth:
                pose = smooth_take({"pose": pose}, self.smooth)["pose"]
        else:
            pose, graph_joints, contact, velocity, own = self._online(ori, acc, tm)
        keyed = graph_joints if own else None   # the joints of the pose handed out, once known
        trans = None
        if tm is not None:
            trans = root_motion.take_translation(contact, velocity, graph_joints, self.fps, floor, tm.low, tm.high,
                                                 tm.foot_weight, tm.stride_gain)
            if not own:  # a blended or smoothed pose is keyed: plant its feet (plant_offset)
                keyed = _keyed_joints(pose, graph_joints)
                trans = root_motion.planted(trans, contact, keyed, graph_joints, tm.low, tm.high, tm.foot_weight,
                                            floor)
            if tm.zupt_strength and (mode == "offline" or tm.zupt_online):
                if keyed is None:
                    keyed = _keyed_joints(pose, graph_joints)
                if mode == "offline":
                    trans = stride_scale.take_translation(trans, keyed, contact, ori, acc, self.fps, tm.zupt_strength,
                                                          tm.zupt_gain, tm.zupt_max_miss, tm.zupt_horizon_s)
                else:
                    trans = stride_stream.online_translation(trans, keyed, contact, ori, acc, self.fps,
                                                             tm.zupt_strength, tm.zupt_gain, tm.zupt_max_miss)
            if tm.level_strength:
                if keyed is None:
                    keyed = _keyed_joints(pose, graph_joints)
                level = step_level.take_translation if mode == "offline" else step_level.online_translation
                trans = level(trans, keyed, contact, tm.level_strength, tm.level_max_step_m, tm.high)
                if floor:   # leveling may lower a foot under the floor it was kept above
                    root_motion.above_floor(trans, keyed)
            if tm.root_sigma and mode == "offline":
                trans = smooth_along_time(trans, tm.root_sigma, np.float64)
                if floor:   # the smoothing may take a foot under the floor it was kept above
                    keyed = _keyed_joints(pose, graph_joints) if keyed is None else keyed
                    root_motion.above_floor(trans, keyed)
            locked = fl.lock_take(pose, trans, contact) if self.foot_lock else pose
            if locked is not pose:
                pose, keyed = locked, None
        if not joints:
            keyed = None
        elif keyed is None:
            keyed = _keyed_joints(pose, graph_joints)
        return Solution(pose, keyed, filled, trans, contact)

    def solve_offline(self, ori, acc, valid=None):
        return self.solve(ori, acc, valid, "offline", translation=False, joints=False).pose

    def solve_online(self, ori, acc, valid=None):
        return self.solve(ori, acc, valid, "online", translation=False, joints=False).pose

    def stream(self, translation=True, floor=False):
        return OnlineStream(self, translation, floor)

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

    def _alloc_translation(self, num, tm):
        if tm is None:
            return None, None
        return np.empty((num, 2), np.float32), np.empty((num, 3), np.float32)

    def _offline(self, ori, acc, tm=None):
        """-> pose, joints, contact, velocity (the last two None without a translation model tm). With
        mirror on, every window runs beside its mirror image in the same graph call, and the pose is
        their mirror_mean (joints: the mean of the two passes' joints, for the root fusion; the joints handed
        out are the pose's forward kinematics, since the pose is not the graph's own)."""
        num = ori.shape[0]
        plan = chunk_plan(num, self.chunk, self.context)
        width = plan[0][2] - plan[0][1] + 2 * self.context if len(plan) > 1 else num
        ori_m, acc_m = mirror_mean.mirror_sensors(ori, acc) if self.mirror else (None, None)
        pose, joints = self._alloc(num)
        contact, velocity = self._alloc_translation(num, tm)
        back = np.empty_like(pose) if self.mirror else None
        back_joints = np.empty_like(joints) if self.mirror and joints is not None else None
        offsets = np.arange(width)
        for b in range(0, len(plan), self.batch):
            group = plan[b:b + self.batch]
            idx = np.array([s for s, _, _ in group])[:, None] + offsets[None, :]
            o, a = ori[idx], acc[idx]
            if self.mirror:
                o, a = np.concatenate([o, ori_m[idx]]), np.concatenate([a, acc_m[idx]])
            p, j = self.run_windows(o, a)
            c = v = None
            if tm is not None:
                c, v = tm.run(o, a, j)
                if self.mirror:   # the translation of the mirror image, mirrored back: the mean of both
                    k = len(group)
                    c = 0.5 * (c[:k] + mirror_mean.mirror_contact(c[k:]))
                    v = 0.5 * (v[:k] + mirror_mean.mirror_velocity(v[k:]))
            for k, (start, c0, c1) in enumerate(group):
                pose[c0:c1] = p[k, c0 - start:c1 - start]
                if back is not None:
                    back[c0:c1] = p[len(group) + k, c0 - start:c1 - start]
                if joints is not None:
                    joints[c0:c1] = j[k, c0 - start:c1 - start]
                if back_joints is not None:
                    back_joints[c0:c1] = j[len(group) + k, c0 - start:c1 - start]
                if c is not None:
                    contact[c0:c1] = c[k, c0 - start:c1 - start]
                    velocity[c0:c1] = v[k, c0 - start:c1 - start]
        if self.mirror:
            pose = mirror_mean.mean_pose(pose, back)
            if joints is not None:
                joints += mirror_mean.mirror_joints(back_joints)
                joints *= 0.5
        return pose, joints, contact, velocity

    def _online(self, ori, acc, tm=None):
        """-> pose (blended unless online_blend is off, smoothed unless smooth is 0), the graph's joints,
        contact, velocity and whether the pose is the graph's own. The root fusion runs on the windows'
        index-20 joints (with anchoring, those of the anchored index-20 row), which the blend and the
        smoothing leave alone (the root drifts less on them: docs/results.md, "The online blend")."""
        num = ori.shape[0]
        blend = TakeBlend(num) if self.online_blend else None
        smooth = TakeSmooth(num, self.smooth) if self.smooth else None
        pose, joints = self._alloc(num)   # with the blend, pose comes from it (joints stay for the root)
        contact, velocity = self._alloc_translation(num, tm)
        for start in range(0, num, ONLINE_BATCH):
            stop = min(start + ONLINE_BATCH, num)
            idx = op.all_window_indices(num, start, stop)
            p, j = self.run_windows(ori[idx], acc[idx])
            p = sensor_anchor.anchor_windows(p, ori[idx], self.anchor)
            if joints is not None:
                joints[start:stop] = j[:, op.OUTPUT_INDEX] if tm is None or not self.anchor else \
                    _keyed_joints(p[:, op.OUTPUT_INDEX], j)
            if blend is None:
                pose[start:stop] = p[:, op.OUTPUT_INDEX]
            else:
                blend.add(start, {"pose": p})
            if smooth is not None:
                smooth.add(start, {"pose": p})
            if tm is not None:
                c, v = tm.run(ori[idx], acc[idx], j)
                contact[start:stop] = c[:, op.OUTPUT_INDEX]
                velocity[start:stop] = v[:, op.OUTPUT_INDEX]
        if blend is None and smooth is None:
            return pose, joints, contact, velocity, not self.anchor
        handed = {"pose": pose} if blend is None else blend.result(np.float64)
        if smooth is not None:
            handed = smooth.result(handed)
        return handed["pose"].astype(np.float32, copy=False), joints, contact, velocity, False


def _keyed_joints(pose, graph_joints):
    """The joints of a pose that is not the graph's own output (None when the graph has no joints)."""
    return None if graph_joints is None else root_relative_joints(pose).astype(np.float32)


class OnlineStream:
    """Live inference: push one frame, get the pose of the frame LATENCY (5) frames earlier.

    The 26-frame window lives in a buffer of twice its length; every frame is written at two places so
    the current window is always one contiguous slice, handed to onnxruntime without copying.
    """

    def __init__(self, engine, translation=True, floor=False):
        self.engine = engine
        self.translation = engine.translation if translation else None
        tm = self.translation
        self.tracker = None if tm is None else root_motion.RootTracker(engine.fps, floor, tm.low, tm.high,
                                                                       tm.foot_weight, tm.stride_gain)
        self.holder = SampleHolder()
        self.blend = StreamBlend() if engine.online_blend else None
        self.smooth = StreamSmooth(engine.smooth) if engine.smooth else None
        self.lock = fl.StreamLock() if tm is not None and engine.foot_lock else None
        self.stride = None if tm is None or not (tm.zupt_strength and tm.zupt_online) else \
            stride_stream.StrideStream(engine.fps, tm.zupt_strength, tm.zupt_gain, tm.zupt_max_miss)
        self.level = None if tm is None or not tm.level_strength else \
            step_level.LevelStream(tm.level_strength, tm.level_max_step_m, tm.high)
        w = op.WINDOW
        self._ori = np.zeros((1, 2 * w, 6, 3, 3), np.float32)
        self._acc = np.zeros((1, 2 * w, 6, 3), np.float32)
        self._pos = 0  # slot of the newest frame in the first half
        self.pushed = 0  # frames entered into the window
        self.skipped = 0  # frames dropped before every sensor had been valid once
        self.filled = self.holder.filled  # (6,) sensors held in the last pushed frame
        self.last_frame = None  # index of the frame (counting every push() call) of the last pose returned
        self._pose = None    # the last pose returned
        self._joints = None  # its joints: the graph's own, or None until asked for (see last_joints)
        self.last_trans = None  # (3,) root translation of the last pose returned (None without translation)
        self.last_contact = None  # (2,) its foot contact probabilities
        self.flushed_trans = []  # root translations of the poses the last flush() returned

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

    def _evaluate(self, frame):
        """Run the window read at `frame` (counting pushed frames from 0) -> that frame's pose (blended
        unless online_blend is off); the root tracker gets the window's index-20 outputs (see _online)."""
        start = self._pos + 1  # oldest frame of the window
        ori = self._ori[:, start:start + op.WINDOW]
        acc = self._acc[:, start:start + op.WINDOW]
        pose, joints = self.engine.run_windows(ori, acc)
        pose = sensor_anchor.anchor_windows(pose, ori, self.engine.anchor)
        root_joints = joints[0, op.OUTPUT_INDEX] if joints is not None else None
        if root_joints is not None and self.tracker is not None and self.engine.anchor:
            root_joints = _keyed_joints(pose[0, op.OUTPUT_INDEX], root_joints)   # fused from the anchored feet
        if self.blend is not None:
            self.blend.add(frame, {"pose": pose[0]})
            pose_t = self.blend.pop(frame)["pose"]
        else:
            pose_t = pose[0, op.OUTPUT_INDEX]
        if self.smooth is not None:
            pose_t = self.smooth.push(frame, {"pose": pose_t}, {"pose": pose[0]})["pose"]
        own = self.blend is None and self.smooth is None and not self.engine.anchor
        self._pose, self._joints = pose_t, (root_joints if own else None)
        if self.tracker is not None:
            c, v = self.translation.run(ori, acc, joints)
            self.last_contact = c[0, op.OUTPUT_INDEX]
            trans = self.tracker.step(self.last_contact, v[0, op.OUTPUT_INDEX], root_joints)
            if not own:  # as Engine.solve: the keyed pose's planted foot stays put
                tm = self.translation
                trans = root_motion.planted(trans, self.last_contact, self.last_joints, root_joints, tm.low,
                                            tm.high, tm.foot_weight, self.tracker.floor)
            if self.stride is not None:   # as Engine.solve online: from the cycles already over
                legs = stride_scale.LEG_SENSORS
                trans = self.stride.step(trans, self.last_joints, self.last_contact, ori[0, op.OUTPUT_INDEX, legs],
                                         acc[0, op.OUTPUT_INDEX, legs])
            if self.level is not None:    # as Engine.solve online
                trans = self.level.step(trans, self.last_joints, self.last_contact)
                if self.tracker.floor:
                    root_motion.above_floor(trans, self.last_joints)
            self.last_trans = trans
            locked = pose_t if self.lock is None else self.lock.step(pose_t, trans, self.last_contact)
            if locked is not pose_t:
                pose_t = self._pose = locked
                self._joints = None
        return pose_t

    @property
    def last_joints(self):
        """(24,3) root-relative joints of the last pose returned (its forward kinematics when it was
        blended or smoothed, computed when first asked for), or None."""
        if self._joints is None and self._pose is not None and "joints" in self.engine.output_names:
            self._joints = root_relative_joints(self._pose).astype(np.float32)
        return self._joints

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
        return self._evaluate(self.pushed - 1 - op.LATENCY)

    def flush(self):
        """End of take: poses of the frames still waiting, the last frame repeated into the future.
        Their root translations (with a translation model) land in `flushed_trans`, in the same order."""
        self.flushed_trans = []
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
                out.append(self._evaluate(frame))
                self.flushed_trans.append(self.last_trans)
        self.pushed = 0  # the stream is finished; a new push starts a new take
        self.skipped = 0
        self.holder = SampleHolder()
        self.filled = self.holder.filled
        if self.blend is not None:
            self.blend.reset()
        if self.tracker is not None:
            self.tracker.reset()
        if self.lock is not None:
            self.lock.reset()
        if self.stride is not None:
            self.stride.reset()
        if self.level is not None:
            self.level.reset()
        return out

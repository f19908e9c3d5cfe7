"""On-the-fly augmentation of training windows: sensor realism, time warp, body size.

Config (additive, top level of a training config; absent or {} = no augmentation, today's windows):

    "augment": {"realism": "light", "time_warp": [0.8, 1.25], "body_scale": 0.1, "p": 0.5}

Each effect is drawn per window, independently, with probability `p` (or its own "p_realism",
"p_time_warp", "p_body_scale"), from a generator seeded by (config seed, sampler epoch, position in
the epoch): the same run gets the same windows, also after a resume. A window with no effect drawn is
the cache's slice, as without augmentation. Otherwise the window's motion is rebuilt and its sensors
synthesised again, `MARGIN` frames wider on each side (so the second difference of the acceleration
sees real neighbours) and cut back:
- time_warp [lo, hi]: playback speed s, log-uniform in [lo, hi], applied to the motion BEFORE the
  IMUs are synthesised: local rotations slerped and the translation interpolated at source frames
  centre + s (k - centre); accelerations then scale by ~s^2, angular rates by s. Clips too short for
  the span at speed s get the largest speed that fits (not below 1).
- body_scale b: bone lengths scaled, a global factor uniform in [1-b, 1+b] times one factor per part
  (legs, spine and head, arms) uniform in [1-b/2, 1+b/2]; the translation follows the legs (stride,
  pelvis height). FK runs with the scaled REST_OFFSETS, so the sensor sites (imu_kinematics, placed
  along the bones) and the joint position targets move; rotations and their targets do not change.
- realism NAME|SPEC: mocap_data.imu_realism (Realism.parse, apply_realism through
  imu_synth.synthesize_from_fk) with a seed drawn per window: noise, bias, mounting, site, jitter.
- calib_tpose_deg d (with calib_hold_deg h, probability p_calib): what a calibration from an imperfect
  session leaves in the sensors (mocap_data.calibration_synth simulates the session itself). A performer
  whose T-pose has every joint (the root too) off by d degrees about a random axis, T_k its bone k's world
  orientation, and a held sensor off its alignment by h degrees, E: then the calibration the wizard computes
  (gaip_blender.calibration: R_GI from the hold, R_BS from the T-pose) turns a true bone orientation B_k and
  free acceleration a into E^T B_k T_k^T E and E^T a, whatever the mounting (it cancels). Applied to the
  window's sensors after the effects above; the targets stay the true pose. Without other effects the
  cache's slice is transformed as it is (no new synthesis).
Mirroring stays `data.mirror` (every clip and its mirror image, as before).

    python -m models.augment_bench --config models/configs/cpu48p_aug.json [--cache DIR | --synthetic N]
                                   [--steps 8] [--batches 40]
measures throughput (frames/s) with and without the config's augmentation on this machine: the sampler
alone, and whole training steps (sampler + forward/backward; same model, the two interleaved after 3
warm-up rounds; data_share = the sampler's part of a step).
"""
from dataclasses import dataclass

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import matrix_to_quat, quat_to_matrix, slerp
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, NUM_JOINTS, REST_OFFSETS
from gaip_mocap.mocap_data.calibration_synth import random_turns
from gaip_mocap.mocap_data.imu_realism import Realism
from gaip_mocap.mocap_data.imu_synth import synthesize_from_fk

MARGIN = 8   # frames synthesised beyond each end of a window (> imu_kinematics.ACC_N)
KEYS = ("realism", "time_warp", "body_scale", "p", "p_realism", "p_time_warp", "p_body_scale",
        "calib_tpose_deg", "calib_hold_deg", "p_calib")
# body parts whose bones share a length factor (SMPL joint indices; the offset of joint j is its bone)
LEGS = (0, 1, 2, 4, 5, 7, 8, 10, 11)
SPINE = (3, 6, 9, 12, 15)
ARMS = (13, 14, 16, 17, 18, 19, 20, 21, 22, 23)


@dataclass(frozen=True)
class Augment:
    realism: object = None        # imu_realism.Realism or None
    time_warp: tuple = None       # (lo, hi) playback speeds or None
    body_scale: float = 0.0
    p_realism: float = 0.5
    p_time_warp: float = 0.5
    p_body_scale: float = 0.5
    fps: float = 60.0
    calib_tpose_deg: float = 0.0
    calib_hold_deg: float = 0.0
    p_calib: float = 0.5

    @classmethod
    def from_config(cls, cfg, fps=60.0):
        """The config's "augment" dict -> Augment, or None when nothing is switched on."""
        if not cfg:
            return None
        if not isinstance(cfg, dict):
            raise InputError("augment must be a mapping", field="augment")
        unknown = sorted(set(cfg) - set(KEYS))
        if unknown:
            raise InputError(f"unknown augment key(s) {unknown}; use {', '.join(KEYS)} (mirroring is data.mirror)",
                             field="augment")
        p = float(cfg.get("p", 0.5))
        probs = {k: float(cfg.get(k, p)) for k in ("p_realism", "p_time_warp", "p_body_scale", "p_calib")}
        for k, v in probs.items():
            if not 0.0 <= v <= 1.0:
                raise InputError(f"{k} must be in [0, 1], not {v}", field=f"augment.{k}")
        realism = cfg.get("realism")
        realism = Realism.parse(realism) if realism not in (None, "", "none") else None
        warp = cfg.get("time_warp")
        if warp is not None:
            if not (isinstance(warp, (list, tuple)) and len(warp) == 2 and 0 < float(warp[0]) <= float(warp[1])):
                raise InputError(f"time_warp must be [lo, hi] with 0 < lo <= hi, not {warp!r}",
                                 field="augment.time_warp")
            warp = (float(warp[0]), float(warp[1]))
        scale = float(cfg.get("body_scale", 0.0))
        if not 0.0 <= scale < 0.5:
            raise InputError(f"body_scale must be in [0, 0.5), not {scale}", field="augment.body_scale")
        calib = {}
        for k in ("calib_tpose_deg", "calib_hold_deg"):
            v = float(cfg.get(k, 0.0))
            if not (np.isfinite(v) and 0.0 <= v <= 45.0):
                raise InputError(f"{k} must be in [0, 45] degrees, not {v}", field=f"augment.{k}")
            calib[k] = v
        aug = cls(realism, warp, scale, fps=float(fps), **probs, **calib)
        return aug if aug.active() else None

    def active(self):
        return bool((self.realism is not None and self.realism.active()) or self.time_warp or self.body_scale
                    or self.calib_tpose_deg or self.calib_hold_deg)

    def draw(self, rng):
        """Per-window choices {speed, scale (24,) bone factors, trans_scale, realism_seed}; each effect has
        its own spawned generator, so switching one off leaves the others' draws alone."""
        g_warp, g_scale, g_real = rng.spawn(3)
        out = {"speed": 1.0, "scale": None, "trans_scale": 1.0, "realism_seed": None}
        if self.time_warp and g_warp.random() < self.p_time_warp:
            lo, hi = np.log(self.time_warp)
            out["speed"] = float(np.exp(g_warp.uniform(lo, hi)))
        if self.body_scale and g_scale.random() < self.p_body_scale:
            b = self.body_scale
            glob = g_scale.uniform(1 - b, 1 + b)
            parts = g_scale.uniform(1 - b / 2, 1 + b / 2, size=3)
            factor = np.empty(len(REST_OFFSETS))
            for part, f in zip((LEGS, SPINE, ARMS), parts):
                factor[list(part)] = glob * f
            out["scale"], out["trans_scale"] = factor, float(glob * parts[0])
        if self.realism is not None and self.realism.active() and g_real.random() < self.p_realism:
            out["realism_seed"] = int(g_real.integers(2 ** 32))
        out["calib"] = None
        if self.calib_tpose_deg or self.calib_hold_deg:
            g_cal = rng.spawn(1)[0]   # a fourth child: the three above draw as they did before this effect
            if g_cal.random() < self.p_calib:
                out["calib"] = calibration_residual(g_cal, self.calib_tpose_deg, self.calib_hold_deg)
        return out


def calibration_residual(gen, tpose_deg, hold_deg):
    """(E (3,3), T (6,3,3)): the held sensor's alignment error and the sensor bones' world orientations in a
    T-pose whose every joint is off by tpose_deg (see the module docstring)."""
    pose = random_turns(gen, tpose_deg, NUM_JOINTS)
    return random_turns(gen, hold_deg, 1)[0], forward_kinematics(pose)[0][list(IMU_JOINTS)]


def apply_calibration_residual(ori, acc, calib):
    """ori (T,6,3,3), acc (T,6,3) true model-frame readings -> what the imperfect calibration hands on."""
    e, t = calib
    e = np.asarray(e, np.float64)
    ori = e.T @ np.asarray(ori, np.float64) @ np.swapaxes(t, -1, -2) @ e
    return ori, np.asarray(acc, np.float64) @ e   # rows: (E^T a)^T = a^T E


def window_rng(seed, epoch, index):
    """The generator of one window: (config seed, sampler epoch, position in the epoch's order)."""
    return np.random.default_rng([int(seed), int(epoch), int(index), 0xA06])


def _source_frames(n, start, window, speed):
    """Fractional source frames (window + 2 MARGIN,) of a window centred where the sampled one is."""
    span = window - 1 + 2 * MARGIN
    if speed > 1.0:
        speed = max(1.0, min(speed, (n - 1) / span))
    k = np.arange(-MARGIN, window + MARGIN, dtype=np.float64)
    centre = start + (window - 1) / 2.0
    u = centre + speed * (k - (window - 1) / 2.0)
    shift = max(0.0, -u[0]) - max(0.0, u[-1] - (n - 1))
    return np.clip(u + shift, 0.0, n - 1), speed


def _quats(clip):
    """The clip's local rotations as quaternions, computed once per clip (kept in the clip dict)."""
    q = clip.get("pose_quat")
    if q is None:
        q = clip["pose_quat"] = matrix_to_quat(np.asarray(clip["pose"], dtype=np.float64)).astype(np.float32)
    return q


def _resample(clip, u):
    """Local rotations (slerp) and translation (linear) at fractional frames u; exact at integers."""
    pose, trans = clip["pose"], clip["trans"]
    i0 = np.minimum(np.floor(u).astype(int), len(pose) - 1)
    i1 = np.minimum(i0 + 1, len(pose) - 1)
    f = u - i0
    if not np.any(f > 1e-9):
        return pose[i0].astype(np.float64), trans[i0].astype(np.float64)
    q = _quats(clip)
    q0, q1 = q[i0], q[i1]
    rots = quat_to_matrix(slerp(q0, q1, np.broadcast_to(f[:, None], q0.shape[:2])))
    tr = (1 - f)[:, None] * trans[i0] + f[:, None] * trans[i1]
    return rots, tr


def targets_from_fk(glob, joints):
    """rel_rot (T,15,3,3) = R_root^T G_j of the reduced joints, rel_pos (T,23,3) = R_root^T (p_j - p_root)."""
    from gaip_mocap.gaip_blender import skeleton as S
    root_t = np.swapaxes(glob[:, 0], -1, -2)
    rel_rot = root_t[:, None] @ glob[:, list(S.REDUCED_JOINTS)]
    rel_pos = np.einsum("tij,tnj->tni", root_t, joints[:, 1:] - joints[:, :1])
    return rel_rot, rel_pos


def augmented_window(clip, start, window, aug, rng, choice=None):
    """One training window of a prepared clip (models.data.prepare: pose, trans, ori, acc, rel_rot,
    rel_pos) with the effects drawn from rng (or given as `choice`, Augment.draw's dict).
    -> ({ori, acc, rel_rot, rel_pos} float32, choice + {"speed" used, "source_frames" (window,)})."""
    choice = dict(aug.draw(rng) if choice is None else choice)
    calib = choice.get("calib")
    if choice["speed"] == 1.0 and choice["scale"] is None and choice["realism_seed"] is None:
        sl = slice(start, start + window)
        choice["source_frames"] = np.arange(start, start + window, dtype=np.float64)
        out = {k: clip[k][sl] for k in ("ori", "acc", "rel_rot", "rel_pos")}
        if calib is not None:
            ori, acc = apply_calibration_residual(out["ori"], out["acc"], calib)
            out["ori"], out["acc"] = ori.astype(np.float32), acc.astype(np.float32)
        return out, choice
    n = len(clip["pose"])
    u, speed = _source_frames(n, start, window, choice["speed"])
    choice["speed"], choice["source_frames"] = speed, u[MARGIN:MARGIN + window]
    rots, trans = _resample(clip, u)
    offsets = REST_OFFSETS if choice["scale"] is None else REST_OFFSETS * np.asarray(choice["scale"])[:, None]
    trans = trans * choice["trans_scale"]
    glob, joints = forward_kinematics(rots, trans, offsets=offsets)
    realism = aug.realism if choice["realism_seed"] is not None else None
    ori, acc = synthesize_from_fk(glob, joints, aug.fps, rng=choice["realism_seed"], realism=realism,
                                  offsets=offsets)
    if calib is not None:
        ori, acc = apply_calibration_residual(ori, acc, calib)
    rel_rot, rel_pos = targets_from_fk(glob, joints)
    cut = slice(MARGIN, MARGIN + window)
    out = {"ori": ori[cut], "acc": acc[cut], "rel_rot": rel_rot[cut], "rel_pos": rel_pos[cut]}
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}, choice

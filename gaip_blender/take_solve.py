"""From an IMU file to SMPL poses, bpy-free: import, bring to the model's frame rate, solve.

This is the half of baking that does not need Blender (blender/baking.py does the other half), so
the operator, the batch operator, the `bake` command and the benchmark all run the same steps.
"""
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .rotations import matrix_to_quat, quat_to_matrix, slerp

MODES = ("offline", "online")
FPS_TOLERANCE = 0.01  # relative: a file within 1 % of the model's rate is used as is
MAX_NAME = 63  # Blender 4.2-4.4 ID names are at most 63 bytes


@dataclass
class SolvedTake:
    path: str
    name: str  # the take's name: the file name without its extension
    fps: float  # frame rate of `pose` (the model's)
    pose: np.ndarray  # (T,24,3,3) SMPL local rotations
    filled: np.ndarray  # (T,6) bool: samples the invalid-sample rule replaced
    mode: str
    source_fps: float
    mapping: list = field(default_factory=list)
    notes: list = field(default_factory=list)  # the recording's notes (damage, gaps, invalid samples), then ours
    seconds: dict = field(default_factory=dict)  # {"import": s, "solve": s}
    missing: object = None  # (T,) bool: frames made from a gap of the file's timestamps (no record), or None
    trans: object = None  # (T,3) SMPL root translation (gaip_blender.root_motion), or None: in place
    contact: object = None  # (T,2) foot contact probabilities, or None
    translation_note: str = ""  # why trans is None although it was asked for ("" otherwise)

    def __len__(self):
        return int(self.pose.shape[0])


def take_name(path):
    """The Action name of a take: its file stem, cut to what every supported Blender accepts."""
    name = Path(path).stem or "take"
    raw = name.encode("utf-8")[:MAX_NAME]
    return raw.decode("utf-8", errors="ignore")


def resample_imu(ori, acc, valid, fps_in, fps_out):
    """Bring (ori (T,6,3,3), acc (T,6,3), valid (T,6)) from fps_in to fps_out.

    Orientations are slerped, accelerations interpolated linearly; an output sample is valid only
    if both source samples it is made of are. Output frame k is at time k / fps_out.
    """
    num = ori.shape[0]
    src = _source_frames(num, fps_in, fps_out)
    if src is None:
        return ori, acc, valid
    i0, i1, w = src
    bad = ~np.all(np.isfinite(ori), axis=(-1, -2))  # slerp of NaN is NaN; keep it flagged, not spread
    safe = np.where(bad[..., None, None], np.eye(3), ori)
    q = matrix_to_quat(safe)
    out_ori = quat_to_matrix(slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (len(w), 6))))
    out_acc = acc[i0] * (1 - w)[:, None, None] + acc[i1] * w[:, None, None]
    ok = np.asarray(valid, dtype=bool) & ~bad
    out_valid = ok[i0] & (ok[i1] | (w < 1e-9)[:, None])
    return out_ori, out_acc, out_valid


def resample_mask(mask, fps_in, fps_out):
    """A (T,...) bool per-frame mask brought to fps_out the way resample_imu brings `valid`: an output
    frame is flagged when a source frame it is made of is."""
    mask = np.asarray(mask, dtype=bool)
    src = _source_frames(mask.shape[0], fps_in, fps_out)
    if src is None:
        return mask
    i0, i1, w = src
    used = (w >= 1e-9).reshape((-1,) + (1,) * (mask.ndim - 1))
    return mask[i0] | (mask[i1] & used)


def _source_frames(num, fps_in, fps_out):
    """(i0, i1, w): output frame k (time k / fps_out) lies between source frames i0 and i1 at weight w;
    None when the rates are close enough to use the frames as they are."""
    if num < 2 or abs(fps_in - fps_out) <= FPS_TOLERANCE * fps_out:
        return None
    duration = (num - 1) / fps_in
    x = np.arange(int(np.floor(duration * fps_out + 1e-6)) + 1) * (fps_in / fps_out)
    i0 = np.clip(np.floor(x + 1e-9).astype(int), 0, num - 1)
    i1 = np.minimum(i0 + 1, num - 1)
    return i0, i1, np.clip(x - i0, 0.0, 1.0)


def solve_take(path, engine, mode="offline", sensor_map=None, translation=True, floor=False):
    """Import one IMU file and solve it with `engine` (gaip_blender.engine.Engine) -> SolvedTake.

    translation: estimate the root translation when the engine has a translation model (else
    `trans` is None and `translation_note` says why); floor: keep the feet above the rest floor.
    Raises InputError (naming the file) for unreadable, uncalibrated or too short files.
    """
    from .importers import load_imu_file

    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    t0 = time.perf_counter()
    rec = load_imu_file(path, sensor_map)
    ori = rec.require_calibrated()
    if len(rec) < 1:
        raise InputError("the file holds no frames", path=path)
    notes = list(rec.notes)
    ori, acc, valid = resample_imu(ori, rec.acc, rec.valid, rec.fps, engine.fps)
    missing = resample_mask(rec.missing_frames if rec.missing_frames is not None else np.zeros(len(rec), bool),
                            rec.fps, engine.fps)
    if len(ori) != len(rec):
        notes.append(f"resampled {len(rec)} frames at {rec.fps:g} fps to {len(ori)} at {engine.fps:g} fps")
    t1 = time.perf_counter()
    try:
        sol = engine.solve(ori, acc, valid, mode=mode, translation=translation, floor=floor)
    except InputError as exc:
        raise InputError(str(exc), path=path) from None
    t2 = time.perf_counter()
    if sol.filled.any():
        notes.append(f"{int(sol.filled.sum())} invalid sensor samples held (see docs/baking.md)")
    return SolvedTake(path=str(path), name=take_name(path), fps=float(engine.fps), pose=sol.pose,
                      filled=sol.filled, mode=mode, source_fps=float(rec.fps), mapping=list(rec.mapping),
                      notes=notes, seconds={"import": t1 - t0, "solve": t2 - t1}, missing=missing,
                      trans=sol.trans, contact=sol.contact,
                      translation_note=getattr(engine, "translation_note", "") if translation and sol.trans is None
                      else "")

"""Root translation metrics (the `evaluate` command's root_err_cm, drift_pct, foot_skate_cm_s).

- root_err_cm: root (pelvis) position error in windows of WINDOW_S = 10 s starting every STRIDE_S = 1 s,
  both trajectories aligned at the window's start (each window starts from the true position), mean
  over the window's frames, then over windows. A clip shorter than 10 s is one window, the whole clip.
- drift_pct: the error at each window's end as a percentage of the distance the true root travelled in
  it (path length sampled every PATH_STEP frames, 3-D), 100 * sum(end errors) / sum(distances) over the
  windows that travel at least MIN_DISTANCE_M; None for a clip with no such window (moving on the spot).
- foot_skate_cm_s: mean speed of the predicted foot joints over the frames where the ground truth says
  the foot is on the ground (mocap_data.root_truth.foot_contacts), minus the true feet's mean speed over
  the same frames (cm/s; the true feet are not perfectly still either). None without contact frames.
Per-sequence values, then mean and std over the sequences that have one (`aggregate`).
"""
import numpy as np

from gaip_mocap.gaip_blender.root_motion import FOOT_JOINTS
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS

from .root_truth import foot_contacts

WINDOW_S = 10.0
STRIDE_S = 1.0
PATH_STEP = 10
MIN_DISTANCE_M = 0.5
KEYS = ("root_err_cm", "drift_pct", "foot_skate_cm_s")


def window_starts(num, fps, window_s=WINDOW_S, stride_s=STRIDE_S):
    """(starts, length): windows of `length` frames (the whole clip when shorter)."""
    length = min(num, int(round(window_s * fps)))
    stride = max(1, int(round(stride_s * fps)))
    return np.arange(0, num - length + 1, stride), length


def path_length(p, step=PATH_STEP):
    idx = np.unique(np.r_[np.arange(0, len(p), step), len(p) - 1])
    return float(np.linalg.norm(np.diff(p[idx], axis=0), axis=-1).sum())


def root_errors(p_pred, p_true, fps):
    """{"root_err_cm", "drift_pct"} of root trajectories p_pred, p_true (T,3) in metres."""
    p_pred, p_true = np.asarray(p_pred, np.float64), np.asarray(p_true, np.float64)
    starts, length = window_starts(len(p_true), fps)
    errs, ends, dists = [], [], []
    for s in starts:
        d = (p_pred[s:s + length] - p_pred[s]) - (p_true[s:s + length] - p_true[s])
        e = np.linalg.norm(d, axis=-1)
        errs.append(e.mean())
        dist = path_length(p_true[s:s + length])
        if dist >= MIN_DISTANCE_M:
            ends.append(e[-1])
            dists.append(dist)
    return {"root_err_cm": 100.0 * float(np.mean(errs)) if errs else None,
            "drift_pct": 100.0 * float(np.sum(ends) / np.sum(dists)) if dists else None}


def world_joints(trans, joints_rel):
    """World joint positions from SMPL trans (T,3) and root-relative, world-oriented joints (T,24,3)."""
    pelvis = np.asarray(REST_OFFSETS[0], np.float64) + np.asarray(trans, np.float64)
    return pelvis[:, None] + np.asarray(joints_rel, np.float64)


def foot_skate(joints_pred_world, joints_true_world, fps, contact=None):
    """Predicted minus true mean foot speed (cm/s) over the true contact frames, or None."""
    contact = foot_contacts(joints_true_world, fps) if contact is None else np.asarray(contact, bool)
    if len(contact) < 2:
        return None
    feet = list(FOOT_JOINTS)
    sp = np.linalg.norm(np.diff(np.asarray(joints_pred_world)[:, feet], axis=0), axis=-1) * fps
    st = np.linalg.norm(np.diff(np.asarray(joints_true_world)[:, feet], axis=0), axis=-1) * fps
    c = contact[1:]
    if not c.any():
        return None
    return 100.0 * float(sp[c].mean() - st[c].mean())


def sequence_metrics(trans_pred, joints_rel_pred, joints_true_world, fps=60.0):
    """The three metrics of one sequence. trans_pred (T,3) SMPL trans, joints_rel_pred (T,24,3) the
    pose model's root-relative joints, joints_true_world (T,24,3) world positions."""
    pw = world_joints(trans_pred, joints_rel_pred)
    out = root_errors(pw[:, 0], np.asarray(joints_true_world)[:, 0], fps)
    out["foot_skate_cm_s"] = foot_skate(pw, joints_true_world, fps)
    return out


def aggregate(per_sequence, keys=KEYS):
    """{key: {"mean", "std", "sequences"} | None} over the sequences that have the key's value."""
    out = {}
    for key in keys:
        vals = [s[key] for s in per_sequence if s.get(key) is not None]
        out[key] = None if not vals else {"mean": float(np.mean(vals)), "std": float(np.std(vals)),
                                         "sequences": len(vals)}
    return out


def acc_integration(acc_root, fps):
    """Baseline trajectory (T,3): the pelvis sensor's free acceleration (T,3) integrated twice from
    rest (v = 0, p = 0 at frame 0)."""
    a = np.asarray(acc_root, np.float64)
    v = np.cumsum(a, axis=0) / fps
    v -= v[0]
    p = np.cumsum(v, axis=0) / fps
    return p - p[0]


BASELINES = ("inplace", "acc_integration")


def true_world_joints(gt_pose, gt_trans):
    """World joint positions (T,24,3) of a ground truth (local rotations + SMPL trans)."""
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    return forward_kinematics(np.asarray(gt_pose, np.float64), np.asarray(gt_trans, np.float64))[1]


def with_baselines(trans_pred, joints_rel_pred, acc, joints_true_world, fps=60.0):
    """{"estimate": metrics | None (trans_pred None), "inplace": ..., "acc_integration": ...}: the
    estimate beside the two baselines, every one with the same pose (the pose model's joints):
    in place = the root never moves; acc_integration = the pelvis sensor's (acc[:, 5]) free
    acceleration integrated twice from rest."""
    num = len(joints_true_world)
    out = {"estimate": None if trans_pred is None else
           sequence_metrics(trans_pred, joints_rel_pred, joints_true_world, fps)}
    out["inplace"] = sequence_metrics(np.zeros((num, 3)), joints_rel_pred, joints_true_world, fps)
    out["acc_integration"] = sequence_metrics(acc_integration(np.asarray(acc)[:, 5], fps), joints_rel_pred,
                                              joints_true_world, fps)
    return out

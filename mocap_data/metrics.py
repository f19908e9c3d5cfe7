"""Pose metrics as TransPose's `articulate` evaluator defines them (docs/references.md#metrics), numpy only.

Both poses are SMPL local rotations (T,24,3,3). As in TransPose's PoseEvaluator, the ignored joints are
set to identity in *local* space in prediction and ground truth alike before forward kinematics; no
translation is applied (positions are root-relative) and positions are aligned at the root joint.

- sip_deg: mean global angle error of joints SIP_JOINTS (hips, shoulders), degrees.
- ang_deg: mean global angle error over all 24 joints, degrees.
- pos_cm: mean joint position error after root alignment, centimetres.
- jitter: mean |third finite difference| of the predicted joint positions x fps^3, in 100 m/s^3.
- mesh_cm: mean vertex error, centimetres, root aligned; only with the user's SMPL model file (.npz,
  smpl_mesh.py), else None.

Angle between rotations = |axis-angle(R_pred^T R_gt)|. Dataset score = mean of per-sequence means,
"±" = population std over sequences.
"""
import numpy as np

from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import geodesic_angle
from gaip_mocap.gaip_blender.skeleton import IGNORED_JOINTS, SIP_JOINTS

METRIC_KEYS = ("sip_deg", "ang_deg", "pos_cm", "jitter", "mesh_cm")


def _masked(local):
    local = np.array(local, dtype=np.float64, copy=True)
    local[:, list(IGNORED_JOINTS)] = np.eye(3)
    return local


def global_angle_errors(pose_p, pose_t):
    """(T,24) global angle error in degrees, ignored joints identity in local first."""
    gp, _ = forward_kinematics(_masked(pose_p))
    gt, _ = forward_kinematics(_masked(pose_t))
    return np.degrees(geodesic_angle(gp, gt))


def joint_positions(pose, trans=None):
    """FK joint positions (T,24,3) of a local pose with ignored joints masked (no trans: root-relative)."""
    return forward_kinematics(_masked(pose), trans)[1]


def position_errors(pose_p, pose_t, trans_p=None, trans_t=None):
    """(T,24) joint distance in metres after aligning the root joint of prediction onto ground truth."""
    return _aligned_distance(joint_positions(pose_p, trans_p), joint_positions(pose_t, trans_t))


def _aligned_distance(jp, jt, align_joint=0):
    offset = jt[:, align_joint:align_joint + 1] - jp[:, align_joint:align_joint + 1]
    return np.linalg.norm(jp + offset - jt, axis=-1)


def jitter_of_positions(joints, fps):
    """Mean |third finite difference| x fps^3 of joint positions (T,J,3), in m/s^3. 0 when T < 4."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[0] < 4:
        return 0.0
    d3 = joints[3:] - 3 * joints[2:-1] + 3 * joints[1:-2] - joints[:-3]
    return float(np.linalg.norm(d3 * fps ** 3, axis=-1).mean())


def mesh_error(pose_p, pose_t, smpl_model=None, frames_per_block=64):
    """Mean vertex error in cm after root alignment, or None when no SMPL model was given.

    The project ships no SMPL body model (its licence forbids redistribution), so without one the
    metric is *unavailable* and reported as None, never 0. smpl_model: a path to the user's .npz
    model or a loaded smpl_mesh.SmplModel. Skinned in blocks of frames to bound memory.
    """
    if smpl_model is None:
        return None
    from .smpl_mesh import SmplModel, load_smpl_model, skin

    model = smpl_model if isinstance(smpl_model, SmplModel) else load_smpl_model(smpl_model)
    pose_p, pose_t = _masked(pose_p), _masked(pose_t)
    total, count = 0.0, 0
    for start in range(0, len(pose_p), frames_per_block):
        vp, jp = skin(model, pose_p[start:start + frames_per_block])
        vt, jt = skin(model, pose_t[start:start + frames_per_block])
        err = np.linalg.norm(vp + (jt[:, :1] - jp[:, :1]) - vt, axis=-1)
        total += float(err.sum())
        count += err.size
    return total / count * 100.0


def sequence_metrics(pose_p, pose_t, fps=60.0, smpl_model=None):
    """Per-sequence means of every metric. pose_p, pose_t: (T,24,3,3) local rotations."""
    pose_p = np.asarray(pose_p, dtype=np.float64)
    pose_t = np.asarray(pose_t, dtype=np.float64)
    if pose_p.shape != pose_t.shape or pose_p.shape[1:] != (24, 3, 3):
        raise ValueError(f"pose shapes differ or are not (T,24,3,3): {pose_p.shape} vs {pose_t.shape}")
    gae = global_angle_errors(pose_p, pose_t)
    jp, jt = joint_positions(pose_p), joint_positions(pose_t)
    return {
        "sip_deg": float(gae[:, list(SIP_JOINTS)].mean()),
        "ang_deg": float(gae.mean()),
        "pos_cm": float(_aligned_distance(jp, jt).mean() * 100.0),
        "jitter": jitter_of_positions(jp, fps) / 100.0,
        "mesh_cm": mesh_error(pose_p, pose_t, smpl_model),
    }


def aggregate(per_sequence):
    """Dataset mean and std (of the per-sequence means) per metric; None where unavailable."""
    out = {}
    for key in METRIC_KEYS:
        vals = [s[key] for s in per_sequence if s.get(key) is not None]
        if not vals or len(vals) != len(per_sequence):
            out[key] = None
        else:
            out[key] = {"mean": float(np.mean(vals)), "std": float(np.std(vals))}
    return out

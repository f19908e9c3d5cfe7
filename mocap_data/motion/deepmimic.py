"""Reader for DeepMimic motion JSON on DeepMimic's `humanoid3d` character (docs/references.md#deepmimic-motion).

A file is {"Loop": "none"|"wrap", "Frames": [[duration, pose...], ...]}: the first value of a frame is
its duration in seconds, then 43 pose values in joint-ID order of humanoid3d: root position (x, y, z,
metres) and root rotation (w, x, y, z, world frame), then per joint a quaternion (w, x, y, z, local)
for a spherical joint, one angle in radians about the local z axis for a revolute one (knees, elbows)
and nothing for a fixed one (wrists). World +y is up and the character faces +x (its right is +z).
Zero rotations are the character's rest: standing, arms hanging straight down, so the skeleton map
declares "rest": "zero" (an arms-down rest is a T-pose up to a swing about the forward axis, which the
retargeter turns back). The character has no toes, hands, collars or second spine joint; `neck_end`
is an end site at the centre of the head (the `neck` body), so the SMPL neck has a direction to follow.
"""
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_rotation, quat_to_matrix
from .json_file import read_json
from .source import SourceMotion

# humanoid3d's joints in ID order: (name, parent, type, attach offset in the parent's frame, metres)
JOINTS = (
    ("root", -1, "none", (0.0, 0.0, 0.0)),
    ("chest", 0, "spherical", (0.0, 0.236151, 0.0)),
    ("neck", 1, "spherical", (0.0, 0.223894, 0.0)),
    ("right_hip", 0, "spherical", (0.0, 0.0, 0.084887)),
    ("right_knee", 3, "revolute", (0.0, -0.421546, 0.0)),
    ("right_ankle", 4, "spherical", (0.0, -0.409870, 0.0)),
    ("right_shoulder", 1, "spherical", (-0.02405, 0.24350, 0.18311)),
    ("right_elbow", 6, "revolute", (0.0, -0.274788, 0.0)),
    ("right_wrist", 7, "fixed", (0.0, -0.258947, 0.0)),
    ("left_hip", 0, "spherical", (0.0, 0.0, -0.084887)),
    ("left_knee", 9, "revolute", (0.0, -0.421546, 0.0)),
    ("left_ankle", 10, "spherical", (0.0, -0.409870, 0.0)),
    ("left_shoulder", 1, "spherical", (-0.02405, 0.24350, -0.18311)),
    ("left_elbow", 12, "revolute", (0.0, -0.274788, 0.0)),
    ("left_wrist", 13, "fixed", (0.0, -0.258947, 0.0)),
)
HEAD_END = ("neck_end", 2, "end", (0.0, 0.175, 0.0))  # the neck body's (head sphere's) centre
DOF = {"none": 7, "spherical": 4, "revolute": 1, "fixed": 0}
POSE_SIZE = sum(DOF[t] for _, _, t, _ in JOINTS)       # 43
FRAME_SIZE = 1 + POSE_SIZE                              # 44: the duration comes first
DURATION_TOL = 1e-3                                     # relative; DeepMimic files repeat one duration
_MIN_QUAT_NORM = 1e-6


def _layout():
    """[(joint index, type, first column of its values in a frame incl. the duration)]."""
    out, col = [], 1
    for j, (_, _, kind, _) in enumerate(JOINTS):
        out.append((j, kind, col))
        col += DOF[kind]
    return out


LAYOUT = _layout()
NAMES = [n for n, _, _, _ in JOINTS] + [HEAD_END[0]]


def _frames(doc, path):
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise InputError('not a DeepMimic motion: expected a JSON object with "Frames"', path=path)
    rows = doc["Frames"]
    if not isinstance(rows, list) or not rows:
        raise InputError('"Frames" must be a non-empty list of frames', path=path, field="Frames")
    data = np.empty((len(rows), FRAME_SIZE))
    for f, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != FRAME_SIZE:
            n = len(row) if isinstance(row, list) else "no list"
            raise InputError(f"expected {FRAME_SIZE} values (duration + {POSE_SIZE} pose values of DeepMimic's "
                             f"humanoid3d), found {n}", path=path, frame=f)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
            raise InputError("non-numeric value", path=path, frame=f)
        data[f] = row
        if not np.isfinite(data[f]).all():
            raise InputError("non-finite value", path=path, frame=f)
    return data


def _fps(durations, path):
    d0 = durations[0]
    if d0 <= 0:
        raise InputError(f"frame duration must be positive, found {d0:g} s", path=path, frame=0)
    # the last frame's duration is not used by DeepMimic (often 0)
    for f, d in enumerate(durations[:-1]):
        if abs(d - d0) > DURATION_TOL * d0:
            raise InputError(f"frame duration {d:g} s differs from frame 0's {d0:g} s "
                             "(variable frame timing is not supported)", path=path, frame=f)
    return 1.0 / d0


def read_deepmimic(path):
    path = Path(path)
    data = _frames(read_json(path, "DeepMimic motion"), path)
    fps = _fps(data[:, 0], path)
    T, J = data.shape[0], len(NAMES)
    local = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    root = data[:, 1:4].copy()
    for j, kind, col in LAYOUT:
        if kind == "fixed":
            continue
        if kind == "revolute":
            local[:, j] = axis_rotation("Z", data[:, col])
            continue
        q = data[:, col + 3:col + 7] if kind == "none" else data[:, col:col + 4]
        norm = np.linalg.norm(q, axis=-1)
        bad = np.flatnonzero(norm < _MIN_QUAT_NORM)
        if bad.size:
            raise InputError("zero-norm quaternion", path=path, frame=int(bad[0]), field=JOINTS[j][0])
        local[:, j] = quat_to_matrix(q / norm[:, None])  # (w, x, y, z)
    parents = np.array([p for _, p, _, _ in JOINTS] + [HEAD_END[1]], dtype=int)
    offsets = np.array([o for _, _, _, o in JOINTS] + [HEAD_END[3]], dtype=np.float64)
    return SourceMotion(path=str(path), names=list(NAMES), parents=parents, offsets=offsets,
                        local_rots=local, root_pos=root, fps=fps, units_to_m=1.0, fmt="deepmimic")

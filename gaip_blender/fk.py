"""Forward kinematics over the SMPL tree (numpy)."""
import numpy as np

from . import frame_math as fm
from .skeleton import PARENTS, REST_OFFSETS


def forward_kinematics(local_rots, root_trans=None, offsets=REST_OFFSETS, parents=PARENTS):
    """local_rots (...,24,3,3), root_trans (...,3) -> (global_rots (...,24,3,3), positions (...,24,3)).

    The pelvis is placed at offsets[0] + root_trans, so zero translation gives SMPL's rest height.
    """
    local_rots = np.asarray(local_rots, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    lead = local_rots.shape[:-3]
    glob = np.empty_like(local_rots)
    pos = np.empty(lead + (len(parents), 3))
    for j, p in enumerate(parents):
        if p < 0:
            glob[..., j, :, :] = local_rots[..., j, :, :]
            pos[..., j, :] = offsets[j]
            if root_trans is not None:
                pos[..., j, :] += np.asarray(root_trans, dtype=np.float64)
        else:
            glob[..., j, :, :] = glob[..., p, :, :] @ local_rots[..., j, :, :]
            pos[..., j, :] = pos[..., p, :] + np.einsum("...ij,j->...i", glob[..., p, :, :], offsets[j])
    return glob, pos


def global_to_local(global_rots, parents=PARENTS):
    global_rots = np.asarray(global_rots, dtype=np.float64)
    local = np.empty_like(global_rots)
    for j, p in enumerate(parents):
        if p < 0:
            local[..., j, :, :] = global_rots[..., j, :, :]
        else:
            local[..., j, :, :] = np.swapaxes(global_rots[..., p, :, :], -1, -2) @ global_rots[..., j, :, :]
    return local


def _depth_levels(parents=PARENTS):
    """[(joints, parents)] per depth level below the root, each a slice where the indices run
    consecutively (SMPL's do, but for one parent list), else an index array."""
    parents = np.asarray(parents)
    depth = np.zeros(len(parents), int)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1

    def compact(idx):
        idx = np.asarray(idx)
        return slice(int(idx[0]), int(idx[-1]) + 1) if (np.diff(idx) == 1).all() else idx

    levels = []
    for d in range(1, depth.max() + 1):
        joints = np.flatnonzero(depth == d)
        levels.append((compact(joints), compact(parents[joints]), joints))
    return levels


_LEVELS = _depth_levels()


def root_relative_joints(local_rots, offsets=REST_OFFSETS, parents=PARENTS):
    """local_rots (...,24,3,3) -> joint positions (...,24,3) relative to the root joint, world-oriented
    (what the pose graph's `joints` output holds). The tree is walked a depth level at a time, a few
    numpy calls per level; a single frame of the SMPL tree (the live path's) goes through _frame_joints."""
    local_rots = np.asarray(local_rots, dtype=np.float64)
    if local_rots.shape == (24, 3, 3) and offsets is REST_OFFSETS and parents is PARENTS:
        return _frame_joints(local_rots)
    offsets = np.asarray(offsets, dtype=np.float64)
    levels = _LEVELS if parents is PARENTS else _depth_levels(parents)
    glob = np.empty_like(local_rots)
    pos = np.zeros(local_rots.shape[:-1])
    glob[..., 0, :, :] = local_rots[..., 0, :, :]
    for joints, par, idx in levels:
        gp = glob[..., par, :, :]
        glob[..., joints, :, :] = gp @ local_rots[..., joints, :, :]
        pos[..., joints, :] = pos[..., par, :] + (gp @ offsets[idx, :, None])[..., 0]
    return pos


REST_OFFSET_ROWS = [tuple(float(x) for x in row) for row in np.asarray(REST_OFFSETS, dtype=np.float64)]  # frame_math form
_PARENT_LIST = [int(p) for p in PARENTS]
_HAS_CHILD = [j in set(_PARENT_LIST) for j in range(len(PARENTS))]


def _frame_joints(local_rots):
    """root_relative_joints of one frame (24,3,3) float64 on Python floats (gaip_blender.frame_math):
    a fraction of the level-wise numpy calls' cost on 24 joints."""
    rows = local_rots.tolist()
    glob, pos = [rows[0]] + [None] * 23, [(0.0, 0.0, 0.0)] + [None] * 23
    for j in range(1, 24):
        p = _PARENT_LIST[j]
        pos[j] = fm.add(pos[p], fm.mv(glob[p], REST_OFFSET_ROWS[j]))
        if _HAS_CHILD[j]:
            glob[j] = fm.mm(glob[p], rows[j])
    return np.array(pos)

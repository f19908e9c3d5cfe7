"""Differentiable rotation helpers and forward kinematics with the neutral SMPL offsets (torch).

Vectorised over the joints (gathers + one matmul each, no per-joint loop) so the exported graph stays
small: per-op overhead, not arithmetic, dominates the online 26-frame latency. Only standard ONNX ops
(no linalg.cross / einsum).
"""
import numpy as np
import torch

from gaip_mocap.gaip_blender import skeleton as S

REDUCED = list(S.REDUCED_JOINTS)
PARENTS = [int(p) for p in S.PARENTS]


def _full_from_reduced_index():
    """For each of the 24 joints: slot in [identity, rel_0..rel_14] whose rotation it carries (an
    ignored joint has local identity, so it carries its nearest reduced ancestor's, or the root's)."""
    slot = {j: i + 1 for i, j in enumerate(REDUCED)}
    idx = []
    for j in range(24):
        k = j
        while k != 0 and k not in slot:
            k = PARENTS[k]
        idx.append(0 if k == 0 else slot[k])
    return idx


def _ancestor_matrix():
    """M[j, k] = 1 if bone k (joint k's offset from its parent) lies on the path root -> j."""
    m = np.zeros((24, 24), dtype=np.float32)
    for j in range(1, 24):
        k = j
        while k != 0:
            m[j, k] = 1.0
            k = PARENTS[k]
    return m


FULL_INDEX = torch.tensor(_full_from_reduced_index())
PARENT_INDEX = torch.tensor([0] + PARENTS[1:])
ANCESTORS = torch.tensor(_ancestor_matrix())
OFFSETS = torch.tensor(S.REST_OFFSETS, dtype=torch.float32)


def _cross(a, b):
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return torch.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], dim=-1)


def _normalize(v, eps=1e-8):
    return v / torch.clamp(torch.sqrt((v * v).sum(dim=-1, keepdim=True)), min=eps)


def sixd_to_matrix(d6):
    """(..., 6) -> (..., 3, 3); 6D = columns 0 and 1 (same layout as gaip_blender.rotations)."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = _normalize(a1)
    b2 = _normalize(a2 - (b1 * a2).sum(dim=-1, keepdim=True) * b1)
    b3 = _cross(b1, b2)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_sixd(m):
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def trunk_to_full_global(rel15):
    """15 reduced-joint global rotations (..., 15, 3, 3) relative to the root -> all 24 (..., 24, 3, 3)
    with the root identity and every ignored joint carrying its parent's rotation (local identity)."""
    eye = torch.eye(3, dtype=rel15.dtype, device=rel15.device).expand(rel15.shape[:-3] + (1, 3, 3))
    return torch.index_select(torch.cat([eye, rel15], dim=-3), -3, FULL_INDEX.to(rel15.device))


def global_to_local(glob):
    """(..., 24, 3, 3) global -> local rotations (the root keeps its global rotation)."""
    par = torch.index_select(glob, -3, PARENT_INDEX[1:].to(glob.device))
    rest = torch.matmul(par.transpose(-1, -2), glob[..., 1:, :, :])
    return torch.cat([glob[..., :1, :, :], rest], dim=-3)


def positions(glob):
    """Joint positions (..., 24, 3) relative to the root of global rotations (..., 24, 3, 3)."""
    par = torch.index_select(glob, -3, PARENT_INDEX.to(glob.device))
    bones = torch.matmul(par, OFFSETS.to(glob).unsqueeze(-1)).squeeze(-1)   # (..., 24, 3)
    return torch.matmul(ANCESTORS.to(glob), bones)

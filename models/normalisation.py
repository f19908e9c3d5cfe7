"""THE one place where sensor data are normalised (paper eq. 5-6). It runs inside the exported graph,
so the engine feeds raw calibrated SMPL-frame data and never normalises itself.

Input ori (..., 6, 3, 3) global sensor orientations, acc (..., 6, 3) free accelerations m/s^2, both in
the SMPL world frame, TransPose order (pelvis = index 5). Output (..., 6, 12) per node [acc 3, rot 9]:
  nodes 0-4: R_i' = R_root^T R_i,    a_i' = R_root^T (a_i - a_root)                    (eq. 5-6)
  node 5:    R_root itself (global),  R_root^T a_root   -- the root keeps its own global rotation
             (as DIP/TransPose do), otherwise identity/zero would carry no information.
acc_scale multiplies accelerations afterwards (GAIP: 1.0; the TransPose peer: 1/30).
"""
import torch

ROOT = 5


def normalise(ori, acc, acc_scale=1.0):
    root_t = ori[..., ROOT:ROOT + 1, :, :].transpose(-1, -2)          # (...,1,3,3) R_root^T
    a_root = acc[..., ROOT:ROOT + 1, :]
    rel_ori = torch.matmul(root_t, ori[..., :ROOT, :, :])
    rel_acc = torch.matmul(root_t, (acc[..., :ROOT, :] - a_root).unsqueeze(-1)).squeeze(-1)
    root_acc = torch.matmul(root_t, a_root.unsqueeze(-1)).squeeze(-1)
    r = torch.cat([rel_ori, ori[..., ROOT:ROOT + 1, :, :]], dim=-3)
    a = torch.cat([rel_acc, root_acc], dim=-2) * acc_scale
    return torch.cat([a, r.reshape(r.shape[:-2] + (9,))], dim=-1)

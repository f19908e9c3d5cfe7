"""The exported inference graph: raw calibrated sensor data in, SMPL pose out (docs/dev-interfaces.md,
"Model graph").

  inputs  ori (B,T,6,3,3) global sensor orientations, acc (B,T,6,3) free accelerations m/s^2, SMPL
          world frame, TransPose order; normalisation (eq. 5-6) happens inside (models/normalisation.py)
  outputs pose   (B,T,24,3,3) SMPL local rotations: root = pelvis sensor orientation, the 9 ignored
                 joints identity, the 15 reduced joints from R_p (6D -> Gram-Schmidt)
          joints (B,T,24,3) joint positions relative to the pelvis (pelvis at 0), world-oriented
                 (FK of `pose` with the neutral SMPL offsets); add the root translation to place them
"""
import torch
from torch import nn

from gaip_mocap.gaip_blender import skeleton as S

from .fk_torch import global_to_local, positions, sixd_to_matrix, trunk_to_full_global


class InferenceGraph(nn.Module):
    def __init__(self, regressor):
        super().__init__()
        self.regressor = regressor
        ignored = torch.zeros(24, 1, 1)
        ignored[list(S.IGNORED_JOINTS)] = 1.0
        self.register_buffer("ignored", ignored)

    def forward(self, ori, acc):
        rot6d = self.regressor(ori, acc)["rot6d"]
        rel = trunk_to_full_global(sixd_to_matrix(rot6d))          # root-relative globals, root = I
        local = global_to_local(rel)
        eye = torch.eye(3, dtype=ori.dtype)
        local = local * (1 - self.ignored) + eye * self.ignored     # exact identities
        root = ori[:, :, 5]
        local = torch.cat([root.unsqueeze(2), local[:, :, 1:]], dim=2)
        joints = torch.matmul(root.unsqueeze(2), positions(rel).unsqueeze(-1)).squeeze(-1)
        return local, joints

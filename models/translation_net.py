"""The translation network (torch): foot contacts and a root velocity from the IMUs and the pose
model's joints. Exported as models/translation.onnx (models/translation_export.py); the fusion of its
two outputs into a trajectory is numpy at run time (gaip_blender/root_motion.py).

Inputs (the graph's): ori (B,T,6,3,3), acc (B,T,6,3) as the pose graph takes them, joints (B,T,24,3)
= the pose graph's `joints` output (root-relative, world-oriented). Everything is expressed in the
pelvis sensor's frame first (R = ori[..., 5]), so the network never sees the heading:
  R^T R_i (5 x 9), R^T (a_i - a_root) (5 x 3) and R^T a_root (3) scaled by acc_scale, the up axis in
  the pelvis frame R^T e_y (3), R^T joints (23 x 3) and the velocities of the leg joints R^T dj/dt
  (8 x 3, m/s times joint_vel_scale).
-> Linear + ReLU -> GRU (bidirectional, `layers`) -> Linear + ReLU -> Linear -> 2 contact logits and a
velocity in the pelvis frame (times vel_scale m/s). Outputs: contact = sigmoid(logits) (B,T,2) (left,
right foot), velocity = R v (B,T,3) in m/s, world frame (gravity along -y).
"""
import torch
from torch import nn

LEG_JOINTS = (1, 2, 4, 5, 7, 8, 10, 11)
FEATURES = 45 + 15 + 3 + 3 + 69 + 3 * len(LEG_JOINTS)
DEFAULTS = {"hidden": 64, "layers": 2, "dropout": 0.1, "acc_scale": 1.0 / 30.0, "vel_scale": 2.0,
            "joint_vel_scale": 0.3, "fps": 60.0}


def settings(cfg):
    return {**DEFAULTS, **(cfg or {})}


class TranslationNet(nn.Module):
    def __init__(self, cfg=None):
        super().__init__()
        c = settings(cfg)
        self.cfg = c
        self.acc_scale, self.vel_scale = float(c["acc_scale"]), float(c["vel_scale"])
        self.joint_vel_scale, self.fps = float(c["joint_vel_scale"]), float(c["fps"])
        h = int(c["hidden"])
        self.drop = nn.Dropout(float(c["dropout"]))
        self.inp = nn.Linear(FEATURES, h)
        self.rnn = nn.GRU(h, h, int(c["layers"]), batch_first=True, bidirectional=True)
        self.mid = nn.Linear(2 * h, h)
        self.out = nn.Linear(h, 5)

    def features(self, ori, acc, joints):
        rt = ori[..., 5, :, :].transpose(-1, -2)                                     # (B,T,3,3)
        rel_rot = torch.matmul(rt.unsqueeze(2), ori[..., :5, :, :]).flatten(2)      # (B,T,45)
        a = torch.matmul(rt.unsqueeze(2), acc.unsqueeze(-1)).squeeze(-1)           # (B,T,6,3)
        rel_acc = (a[..., :5, :] - a[..., 5:, :]).flatten(2) * self.acc_scale
        root_acc = a[..., 5, :] * self.acc_scale
        up = ori[..., 5, 1, :]                                                       # R^T e_y
        j = torch.matmul(rt.unsqueeze(2), joints.unsqueeze(-1)).squeeze(-1)        # (B,T,24,3)
        legs = joints[..., list(LEG_JOINTS), :]
        dj = torch.cat([torch.zeros_like(legs[:, :1]), legs[:, 1:] - legs[:, :-1]], dim=1)
        dj = torch.matmul(rt.unsqueeze(2), dj.unsqueeze(-1)).squeeze(-1) * (self.fps * self.joint_vel_scale)
        return torch.cat([rel_rot, rel_acc, root_acc, up, j[..., 1:, :].flatten(2), dj.flatten(2)], dim=-1)

    def forward(self, ori, acc, joints):
        """-> (contact logits (B,T,2), velocity (B,T,3) m/s world)."""
        x = torch.relu(self.inp(self.drop(self.features(ori, acc, joints))))
        y, _ = self.rnn(x)
        o = self.out(torch.relu(self.mid(y)))
        v_local = o[..., 2:] * self.vel_scale
        v = torch.matmul(ori[..., 5, :, :], v_local.unsqueeze(-1)).squeeze(-1)
        return o[..., :2], v


class TranslationGraph(nn.Module):
    """What the .onnx holds: probabilities instead of logits."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, ori, acc, joints):
        logits, v = self.net(ori, acc, joints)
        return torch.sigmoid(logits), v

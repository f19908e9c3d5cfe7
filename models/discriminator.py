"""The pose discriminator D_p (paper §3.5): 2-layer GRU over the pose sequence -> self-attention
pooling over time -> linear -> sigmoid score in [0, 1].

Input: (B, T, 15, 3, 3) root-relative rotation matrices of the 15 reduced joints (orthonormalised,
so D cannot tell predictions from ground truth by the 6D vectors' lengths).
"""
import torch
from torch import nn


class Discriminator(nn.Module):
    def __init__(self, hidden=128, joints=15, layers=2):
        super().__init__()
        self.gru = nn.GRU(joints * 9, hidden, num_layers=layers, batch_first=True)
        self.att = nn.Sequential(nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1))
        self.out = nn.Linear(hidden, 1)

    def logit(self, rot):
        """(B,) the score before the sigmoid."""
        b, t = rot.shape[:2]
        h, _ = self.gru(rot.reshape(b, t, -1))
        w = torch.softmax(self.att(h), dim=1)          # (B, T, 1) attention over time
        return self.out((w * h).sum(dim=1)).squeeze(-1)

    def forward(self, rot):
        return torch.sigmoid(self.logit(rot))

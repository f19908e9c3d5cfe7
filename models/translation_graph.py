"""The exported form of the translation network: the same function as translation_net.TranslationGraph,
with far fewer and cheaper ONNX nodes (what the engine runs once per live frame beside the pose graph).

TranslationNet.features rotates many vectors into the pelvis sensor's frame with batched 3x3 MatMuls,
which onnxruntime runs one small matrix at a time. Here every vector that needs R^T (the five other
sensors' orientation columns, the six accelerations, the 24 joints, the 8 leg-joint velocities) goes
into one (B,T,3,53) tensor X and R^T X is one broadcast multiply and one sum over the row axis. The
features the network was trained on are a fixed linear map of [R^T X, up], so that map is folded into
the first Linear (read off the torch module in float64, `fold_input`): no retraining, same weights
otherwise. The output velocity R v is likewise a multiply and a sum. Parity with TranslationGraph is
checked by models.translation_export (> 1e-4 fails the export) and tests/core/test_translation_train.py.
"""
import copy

import torch
from torch import nn

from .translation_net import LEG_JOINTS

COLUMNS = 15 + 6 + 24 + len(LEG_JOINTS)  # R_i columns, accelerations, joints, leg velocities


def _columns(ori, acc, joints):
    """X (B,T,3,COLUMNS): the world vectors to express in the pelvis frame, coordinates on axis -2."""
    rot = ori[..., :5, :, :].transpose(-3, -2).flatten(-2)                      # (B,T,3,15): [i, n*3 + c]
    legs = joints[..., list(LEG_JOINTS), :]
    dj = torch.cat([torch.zeros_like(legs[:, :1]), legs[:, 1:] - legs[:, :-1]], dim=1)
    return torch.cat([rot, acc.transpose(-1, -2), joints.transpose(-1, -2), dj.transpose(-1, -2)], dim=-1)


def _rotate_t(r, x):
    """R^T X for R (B,T,3,3), X (B,T,3,K): out[j, k] = sum_i R[i, j] X[i, k]."""
    return (r.unsqueeze(-1) * x.unsqueeze(-2)).sum(dim=-3)


def _lean_input(ori, acc, joints):
    r = ori[..., 5, :, :]
    return torch.cat([_rotate_t(r, _columns(ori, acc, joints)).flatten(-2), ori[..., 5, 1, :]], dim=-1)


def fold_input(net):
    """(W (3 * COLUMNS + 3, hidden), b) float64: the first Linear on the lean input [R^T X, up], x @ W + b."""
    net = copy.deepcopy(net).double().eval()
    dims = 3 * COLUMNS + 3
    basis = torch.cat([torch.zeros(1, dims, dtype=torch.float64), torch.eye(dims, dtype=torch.float64)])
    with torch.no_grad():
        feats = _features_from_lean(net, basis)
        out = net.inp(feats)
    b = out[0]
    return out[1:] - b, b


def _features_from_lean(net, lean):
    """TranslationNet.features, computed from the lean input (N, 3 * COLUMNS + 3): exactly linear."""
    n = lean.shape[0]
    out = lean[:, :3 * COLUMNS].reshape(n, 3, COLUMNS)                          # [j, k]
    up = lean[:, 3 * COLUMNS:]
    rel_rot = out[:, :, :15].reshape(n, 3, 5, 3).permute(0, 2, 1, 3).flatten(1)  # (n, 5, j, c)
    a = out[:, :, 15:21].transpose(1, 2)                                         # (n, 6, 3)
    rel_acc = (a[:, :5] - a[:, 5:]).flatten(1) * net.acc_scale
    root_acc = a[:, 5] * net.acc_scale
    j = out[:, :, 21:45].transpose(1, 2)                                         # (n, 24, 3)
    dj = out[:, :, 45:].transpose(1, 2) * (net.fps * net.joint_vel_scale)
    return torch.cat([rel_rot, rel_acc, root_acc, up, j[:, 1:].flatten(1), dj.flatten(1)], dim=-1)


class LeanTranslationGraph(nn.Module):
    """ori, acc, joints -> (contact probabilities (B,T,2), velocity (B,T,3) m/s world)."""

    def __init__(self, net):
        super().__init__()
        w, b = fold_input(net)
        self.inp = nn.Linear(w.shape[0], w.shape[1])
        with torch.no_grad():
            self.inp.weight.copy_(w.T.float())
            self.inp.bias.copy_(b.float())
        self.rnn, self.mid, self.out = copy.deepcopy(net.rnn), copy.deepcopy(net.mid), copy.deepcopy(net.out)
        self.vel_scale = float(net.vel_scale)

    def forward(self, ori, acc, joints):
        h = torch.relu(self.inp(_lean_input(ori, acc, joints)))
        y, _ = self.rnn(h)
        o = self.out(torch.relu(self.mid(y)))
        v_local = o[..., 2:] * self.vel_scale
        v = (ori[..., 5, :, :] * v_local.unsqueeze(-2)).sum(dim=-1)                # R v
        return torch.sigmoid(o[..., :2]), v

"""The GAIP regressor (paper §3.4) and, from the same parts, the peers and ablations.

A Stage = [s-GC per input branch] -> flatten/concat -> Dropout -> Linear -> ReLU -> 2-layer
bidirectional RNN -> Linear(2H, H) + residual -> Linear(H, out)   (docs/references.md#gaip-network, reference layout).

build_model(cfg) is config-driven (models/configs/*.json, key "model"):
  arch          "gaip" (3 stages R_l -> R_a -> R_p), "transpose" (same cascade, no graph, biLSTM,
                acc/30 -- a TransPose-like peer), "dip" (one 2-layer biLSTM straight to pose)
  hidden        RNN width (paper 256)
  rnn           "gru" | "lstm"
  use_sgc       False = ablation V1 (no s-GC: plain flatten)
  uni_adjacency True = "Uni" (one adjacency A + I instead of three subsets)
  acc_scale     multiplies normalised accelerations (GAIP 1.0)
  dropout       after the s-GC module (0.2)
Training switches use_adv (V2) and use_pos_loss (V3) live in cfg["train"].
"""
import torch
from torch import nn

from gaip_mocap.gaip_blender import skeleton as S

from . import skeleton_graphs as G
from .normalisation import normalise
from .sgc import SGC

NUM_LEAF = len(S.IMU_LEAF_JOINTS)      # 5 leaf positions (R_l)
NUM_POS = 23                           # non-root joint positions (R_a)
NUM_ROT = len(S.REDUCED_JOINTS)        # 15 root-relative rotations, 6D (R_p)


class Stage(nn.Module):
    def __init__(self, branches, out_dim, hidden, rnn="gru", layers=2, dropout=0.2, use_sgc=True,
                 uni=False):
        """branches: list of (Graph, channels); inputs to forward() are (B, T, v, c) in that order."""
        super().__init__()
        self.sgc = nn.ModuleList(
            [SGC(g, c, uni=uni) if use_sgc else nn.Identity() for g, c in branches])
        in_dim = sum(g.num_nodes * c for g, c in branches)
        self.drop = nn.Dropout(dropout)
        self.inp = nn.Linear(in_dim, hidden)
        cls = {"gru": nn.GRU, "lstm": nn.LSTM}[rnn]
        self.rnn = cls(hidden, hidden, num_layers=layers, bidirectional=True, batch_first=True)
        self.mid = nn.Linear(2 * hidden, hidden)
        self.out = nn.Linear(hidden, out_dim)

    def pre(self, *xs):
        """Pre-activation of the Linear before the RNN (the dropout is the identity in eval)."""
        b, t = xs[0].shape[:2]
        flat = [m(x).reshape(b, t, -1) for m, x in zip(self.sgc, xs)]
        return self.inp(self.drop(torch.cat(flat, dim=-1)))

    def forward(self, *xs):
        h = torch.relu(self.pre(*xs))
        r, _ = self.rnn(h)
        return self.out(self.mid(r) + h)


class CascadeRegressor(nn.Module):
    """R_l -> R_a -> R_p. forward(ori, acc) -> dict(leaf (B,T,5,3), pos (B,T,23,3), rot6d (B,T,15,6))."""

    def __init__(self, hidden=256, rnn="gru", use_sgc=True, uni_adjacency=False, acc_scale=1.0,
                 dropout=0.2, layers=2):
        super().__init__()
        self.acc_scale = float(acc_scale)
        kw = dict(hidden=hidden, rnn=rnn, layers=layers, dropout=dropout, use_sgc=use_sgc,
                  uni=uni_adjacency)
        imu, trunk, smpl = G.imu_graph(), G.trunk_graph(), G.smpl_graph()
        self.r_l = Stage([(imu, 12)], NUM_LEAF * 3, **kw)
        self.r_a = Stage([(imu, 15)], NUM_POS * 3, **kw)
        self.r_p = Stage([(trunk, 12), (smpl, 3)], NUM_ROT * 6, **kw)
        scatter = torch.zeros(trunk.num_nodes, len(S.IMU_JOINTS))
        for i, node in enumerate(G.TRUNK_IMU_NODES):
            scatter[node, i] = 1.0
        self.register_buffer("scatter", scatter)   # IMU nodes -> trunk nodes, zeros elsewhere

    def features(self, ori, acc):
        return normalise(ori, acc, self.acc_scale)

    def stage_l(self, feat):
        b, t = feat.shape[:2]
        return self.r_l(feat).reshape(b, t, NUM_LEAF, 3)

    def inputs_a(self, feat, leaf):
        """R_a's forward arguments: the IMU features with the leaf positions (root node 5 = 0)."""
        leaf6 = torch.cat([leaf, torch.zeros_like(leaf[..., :1, :])], dim=-2)
        return (torch.cat([feat, leaf6], dim=-1),)

    def inputs_p(self, feat, pos):
        """R_p's forward arguments: the IMU features on the trunk graph, the 24 positions (root 0)."""
        trunk = torch.matmul(self.scatter, feat)
        pos24 = torch.cat([torch.zeros_like(pos[..., :1, :]), pos], dim=-2)
        return trunk, pos24

    def stage_a(self, feat, leaf):
        b, t = feat.shape[:2]
        return self.r_a(*self.inputs_a(feat, leaf)).reshape(b, t, NUM_POS, 3)

    def stage_p(self, feat, pos):
        b, t = feat.shape[:2]
        return self.r_p(*self.inputs_p(feat, pos)).reshape(b, t, NUM_ROT, 6)

    def forward(self, ori, acc):
        feat = self.features(ori, acc)
        leaf = self.stage_l(feat)
        pos = self.stage_a(feat, leaf)
        return {"leaf": leaf, "pos": pos, "rot6d": self.stage_p(feat, pos)}


class DirectRegressor(nn.Module):
    """DIP-like peer: normalised IMU -> one 2-layer biLSTM -> 15 root-relative rotations (6D)."""

    def __init__(self, hidden=512, rnn="lstm", acc_scale=1.0, dropout=0.2, layers=2, **_):
        super().__init__()
        self.acc_scale = float(acc_scale)
        self.net = Stage([(G.imu_graph(), 12)], NUM_ROT * 6, hidden=hidden, rnn=rnn, layers=layers,
                         dropout=dropout, use_sgc=False)

    def features(self, ori, acc):
        return normalise(ori, acc, self.acc_scale)

    def forward(self, ori, acc):
        feat = self.features(ori, acc)
        b, t = feat.shape[:2]
        return {"rot6d": self.net(feat).reshape(b, t, NUM_ROT, 6)}


PRESETS = {
    "gaip": {},
    "transpose": {"use_sgc": False, "rnn": "lstm", "acc_scale": 1.0 / 30.0},
    "dip": {"rnn": "lstm", "hidden": 512},
}


def build_model(cfg):
    cfg = dict(cfg)
    arch = cfg.pop("arch", "gaip")
    if arch not in PRESETS:
        raise ValueError(f"unknown arch {arch!r}; choose one of {sorted(PRESETS)}")
    kw = {**PRESETS[arch], **cfg}
    if arch == "dip":
        return DirectRegressor(**kw)
    return CascadeRegressor(**kw)

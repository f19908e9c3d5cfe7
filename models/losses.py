"""Losses (paper eq. 7-13) and the per-batch targets they compare against.

Regression losses are squared L2 norms per frame (summed over coordinates) averaged over frames and
batch: the paper sums over t; averaging makes the value independent of the window length. The
LSGAN terms are means over the batch, so the paper's relative weight of L_adv at 128-frame windows
corresponds to adv_weight ~ 1/128 here (configs use 0.01).
"""
import torch

from gaip_mocap.gaip_blender import skeleton as S

from .fk_torch import matrix_to_sixd, positions, sixd_to_matrix, trunk_to_full_global

LEAF_IDX = [j - 1 for j in S.IMU_LEAF_JOINTS]   # into the 23 non-root joints


def sq_l2(pred, gt, dims):
    return ((pred - gt) ** 2).sum(dim=dims).mean()


def targets(batch):
    """batch: ori, acc, rel_rot (B,T,15,3,3) root-relative globals, rel_pos (B,T,23,3) in root frame."""
    rel_rot = batch["rel_rot"]
    return {
        "leaf": batch["rel_pos"][:, :, LEAF_IDX],
        "pos": batch["rel_pos"],
        "rot6d": matrix_to_sixd(rel_rot),
        "rot": rel_rot,
        "fk": positions(trunk_to_full_global(rel_rot)),
    }


def loss_leaf(pred, tgt):                      # eq. 7
    return sq_l2(pred, tgt["leaf"], (-2, -1))


def loss_pos_all(pred, tgt):                   # eq. 8
    return sq_l2(pred, tgt["pos"], (-2, -1))


def loss_rot(rot6d, tgt):                      # eq. 10
    return sq_l2(rot6d, tgt["rot6d"], (-2, -1))


def fk_positions(rot):                         # the 24 joints of (B,T,15,3,3) rotations, neutral SMPL offsets
    return positions(trunk_to_full_global(rot))


def loss_fk(rot6d, tgt, fk=None):              # eq. 11; fk: fk_positions of rot6d's matrices, if at hand
    fk = fk_positions(sixd_to_matrix(rot6d)) if fk is None else fk
    return sq_l2(fk, tgt["fk"], (-2, -1))


def second_difference(x):                      # along time (dim 1): x[t+1] - 2 x[t] + x[t-1]
    return x[:, 2:] - 2.0 * x[:, 1:-1] + x[:, :-2]


def loss_smooth(fk, tgt, spare=0.0):
    """Not in the paper: the FK joints' frame-to-frame acceleration against the ground truth's.
    Sensor noise shows up as high-frequency shake that L_pos, an average over frames, barely sees;
    this term scores exactly that (squared L2 of the second differences, in m per frame^2).
    spare > 0 (m per frame^2) weighs each joint's frame by 1 / (1 + (|truth's acceleration| / spare)^2),
    so impulses the truth really has (a hop's take-off and landing) are not damped towards zero, while
    shake where the truth is calm is still scored in full."""
    d_pred, d_true = second_difference(fk), second_difference(tgt["fk"])
    if not spare:
        return sq_l2(d_pred, d_true, (-2, -1))
    w = 1.0 / (1.0 + (d_true.norm(dim=-1) / spare) ** 2)
    return (((d_pred - d_true) ** 2).sum(-1) * w).sum(-1).mean()


def loss_adv(d_fake):                          # eq. 12
    return ((d_fake - 1.0) ** 2).mean()


def loss_disc(d_real, d_fake):                 # eq. 13
    return ((d_real - 1.0) ** 2).mean() + (d_fake ** 2).mean()

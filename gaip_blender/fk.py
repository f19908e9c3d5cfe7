"""Forward kinematics over the SMPL tree (numpy)."""
import numpy as np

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

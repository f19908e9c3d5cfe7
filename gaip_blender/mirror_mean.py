"""Mirror mean: an offline pose is the mean of the graph's solve of the take and of its mirror image.

The take's mirror image (x -> -x, left and right sensors swapped) is a take of the mirrored motion, and the
network was trained on mirrored motion as often as on the motion itself. Solving it and mirroring the result
back gives a second estimate of the same pose whose errors are partly independent of the first (the "flip
test" of image pose estimation). The two are averaged joint by joint in the world frame: the local rotations
of a shoulder and an elbow can trade twist between them, so two estimates of one arm may disagree by 180
degrees locally while the bones lie alike. The mirrored estimate's weight is half the squared cosine of half
the angle between the two (1/2 when they agree, 0 when they are opposite): it is a smooth function of the
poses, so a joint on which the estimates part ways is never switched from one to the other from frame to
frame. Costs one more pass of the pose graph, so it is used offline only (docs/results.md, "Mirror mean").
"""
import numpy as np

from .rotations import gram_schmidt_coordinates, matmul_rows, matmul_t_rows
from .skeleton import IMU_MIRROR_PERM, MIRROR_PERM, PARENTS

_M = np.array([-1.0, 1.0, 1.0], np.float32)
_MM = _M[:, None] * _M[None, :]   # M R M with M = diag(-1, 1, 1), elementwise


def mirror_sensors(ori, acc):
    """ori (..., 6, 3, 3), acc (..., 6, 3) -> the mirrored take's readings (contiguous, the input's dtype)."""
    ori, acc = np.asarray(ori), np.asarray(acc)
    return (np.ascontiguousarray(ori[..., IMU_MIRROR_PERM, :, :] * _MM.astype(ori.dtype)),
            np.ascontiguousarray(acc[..., IMU_MIRROR_PERM, :] * _M.astype(acc.dtype)))


def mirror_pose(pose):
    """Local (or global) joint rotations (..., 24, 3, 3) of a motion -> those of its mirror image."""
    pose = np.asarray(pose)
    return pose[..., MIRROR_PERM, :, :] * _MM.astype(pose.dtype)


def mirror_joints(joints):
    """Root-relative joint positions (..., 24, 3) -> those of the mirror image."""
    joints = np.asarray(joints)
    return joints[..., MIRROR_PERM, :] * _M.astype(joints.dtype)


def mirror_contact(contact):
    """Foot contact probabilities (..., 2) (left, right) -> those of the mirror image."""
    return np.asarray(contact)[..., ::-1]


def mirror_velocity(velocity):
    """Root velocities (..., 3) -> those of the mirror image."""
    velocity = np.asarray(velocity)
    return velocity * _M.astype(velocity.dtype)


def mirrored_weight(glob, glob_mirrored, share=0.5):
    """(...) weight of the mirrored estimate from world-frame rotations (..., 3, 3):
    share * cos^2(angle / 2) = share * (trace(A^T B) + 1) / 4."""
    return _weight(np.einsum("...ab,...ab->...", glob, glob_mirrored), share)


def _weight(trace, share):
    """trace(A^T B) -> share * cos^2(angle / 2)."""
    return share * np.clip((trace + 1.0) / 4.0, 0.0, 1.0)


# The whole take is held as rows: (24, 3, 3, T), one long row per joint and matrix entry (rotations.matmul_rows).
def _rows(pose):
    return np.ascontiguousarray(np.moveaxis(np.asarray(pose, np.float32), 0, -1))


def _global_rows(local):
    glob = np.empty_like(local)
    glob[0] = local[0]
    for j in range(1, len(PARENTS)):
        glob[j] = matmul_rows(glob[PARENTS[j]], local[j])
    return glob


def _local_rows(glob):
    local = np.empty_like(glob)
    local[0] = glob[0]
    for j in range(1, len(PARENTS)):
        local[j] = matmul_t_rows(glob[PARENTS[j]], glob[j])
    return local


def _gram_schmidt_rows(m):
    """(24, 3, 3, T) near-rotations -> rotations from their first two columns (rotations.gram_schmidt)."""
    columns = gram_schmidt_coordinates(m[:, 0, 0], m[:, 1, 0], m[:, 2, 0], m[:, 0, 1], m[:, 1, 1], m[:, 2, 1])
    out = np.empty_like(m)
    for c, column in enumerate(columns):
        for r, coordinate in enumerate(column):
            out[:, r, c] = coordinate
    return out


def mean_pose(pose, mirrored, share=0.5):
    """Local rotations (T, 24, 3, 3) of a solve and of the mirror image's solve -> their mean (local,
    float32), taken per joint on the world-frame rotations, with the mirrored estimate weighted as in
    mirrored_weight."""
    back = _rows(mirrored)[MIRROR_PERM]
    back *= _MM[..., None]   # mirror_pose in the row layout
    glob, other = _global_rows(_rows(pose)), _global_rows(back)
    w = _weight((glob * other).sum(axis=(1, 2)), share)[:, None, None]   # (24, 1, 1, T)
    other -= glob
    other *= w
    glob += other   # (1 - w) glob + w other
    local = _local_rows(_gram_schmidt_rows(glob))
    return np.ascontiguousarray(np.moveaxis(local, -1, 0))

"""SMPL frame <-> Blender armature space, and SMPL rotations -> pose-bone basis rotations (numpy only).

Blender computes a posed bone (armature space) as
    M_j = M_parent @ inv(Rest_parent) @ Rest_j @ Basis_j          (Rest = bone.matrix_local)
so if every driven bone must end up with armature-space orientation W_j = G'_j @ B_j (its rest
orientation B_j turned by the SMPL global rotation G'_j, expressed in armature space), the basis
rotation is
    Q_j = B_j^T @ G'_a^T @ G'_j @ B_j
where a is the nearest driven ancestor of j in the *armature's* hierarchy (identity when there is
none). Undriven bones in between are assumed to stay at rest. This holds for any bone roll, any
rest orientation and any proportions, which is why the conversion reads each bone's rest matrix
instead of assuming SMPL's own.

SMPL is +y up, +z forward, +x subject's left. Blender is +z up and a character faces -y, so
p_blender = SMPL_TO_BLENDER @ p_smpl (a +90 deg turn about x).
"""
import numpy as np

from .fk import forward_kinematics
from .rotations import matrix_to_quat
from .skeleton import NUM_JOINTS, PARENTS, rest_joints

SMPL_TO_BLENDER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
BLENDER_TO_SMPL = SMPL_TO_BLENDER.T

# Joints whose rest positions barely change between a T-pose and an A-pose: used to find how an
# armature's rest pose sits relative to SMPL's frame (pelvis, hips, spine, knees, ankles, neck, head).
FRAME_FIT_JOINTS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 15)

# When a child bone's tail cannot follow its only child (leaf joints), it continues its parent
# direction for this many metres; multi-child joints point at this child (the spine).
LEAF_BONE_LENGTH = 0.08
MAIN_CHILD = {0: 3, 9: 12}


def smpl_to_blender(v):
    """Map points/vectors (...,3) from the SMPL frame to Blender's z-up frame."""
    return np.asarray(v, dtype=np.float64) @ SMPL_TO_BLENDER.T


def rest_bone_layout(joints_smpl=None, parents=PARENTS):
    """Head and tail (24,3) of each bone of a fresh SMPL armature, in Blender's frame.

    Each bone points at its (main) child joint; leaves continue their parent's direction.
    """
    joints = rest_joints() if joints_smpl is None else np.asarray(joints_smpl, dtype=np.float64)
    heads = smpl_to_blender(joints)
    tails = np.empty_like(heads)
    kids = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    for j in range(len(parents)):
        if kids[j]:
            child = MAIN_CHILD.get(j, kids[j][0])
            tails[j] = heads[child]
    for j in range(len(parents)):  # leaves after their parents' tails are known
        if not kids[j]:
            d = heads[j] - heads[parents[j]]
            tails[j] = heads[j] + LEAF_BONE_LENGTH * d / np.linalg.norm(d)
    return heads, tails


def _snap_to_axes(r, tol=0.02):
    """If r is within tol of a signed permutation matrix, return that matrix exactly."""
    snapped = np.round(r)
    if np.all(np.abs(r - snapped) < tol) and np.allclose(snapped @ snapped.T, np.eye(3)) \
            and np.linalg.det(snapped) > 0:
        return snapped
    return r


def frame_from_rest(rest_heads, joints_smpl=None, fit_joints=FRAME_FIT_JOINTS):
    """Similarity (rotation A, scale s) that best maps SMPL rest joints onto an armature's rest heads.

    rest_heads: (24,3) armature-space bone heads in SMPL joint order. Returns (A (3,3), s) such that
    rest_heads ~ s * A @ joints_smpl + t (Umeyama fit over fit_joints). A is snapped to an exact
    axis permutation when the armature is axis-aligned (the usual case: z-up gives SMPL_TO_BLENDER,
    a y-up FBX import gives the identity), so the fit adds no numerical noise there.
    """
    src = (rest_joints() if joints_smpl is None else np.asarray(joints_smpl, dtype=np.float64))[list(fit_joints)]
    dst = np.asarray(rest_heads, dtype=np.float64)[list(fit_joints)]
    src_c, dst_c = src - src.mean(0), dst - dst.mean(0)
    u, sig, vt = np.linalg.svd(dst_c.T @ src_c)
    d = np.sign(np.linalg.det(u @ vt))
    fix = np.diag([1.0, 1.0, d])
    a = _snap_to_axes(u @ fix @ vt)
    s = float((sig * np.diag(fix)).sum() / (src_c ** 2).sum())
    return a, s


def driven_ancestors(arm_parent_names, bone_names):
    """For each SMPL joint, the index of its nearest driven ancestor in the armature (-1 if none).

    arm_parent_names: dict bone name -> parent bone name (or None) for every bone of the armature.
    bone_names: the 24 driven bone names in SMPL joint order.
    """
    index = {n: i for i, n in enumerate(bone_names)}
    out = np.full(len(bone_names), -1)
    for j, name in enumerate(bone_names):
        p = arm_parent_names.get(name)
        seen = set()
        while p is not None and p not in index and p not in seen:
            seen.add(p)
            p = arm_parent_names.get(p)
        out[j] = index.get(p, -1) if p is not None else -1
    return out


def make_continuous(quats, axis=0):
    """Flip quaternion signs along `axis` so neighbours lie in the same hemisphere (for F-curves)."""
    q = np.moveaxis(np.array(quats, dtype=np.float64), axis, 0)
    if q.shape[0] > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def pose_bone_quaternions(local_rots, rest_rots, frame=SMPL_TO_BLENDER, ancestors=PARENTS):
    """SMPL local rotations (T,24,3,3) -> pose-bone rotation_quaternion (T,24,4) wxyz.

    rest_rots: (24,3,3) rotation part of each driven bone's matrix_local (armature space).
    frame: rotation from the SMPL frame to armature space (see frame_from_rest).
    ancestors: nearest driven ancestor per joint in the armature (driven_ancestors); SMPL's own
    parents for an armature built by this project. Quaternions are sign-continuous over T.
    """
    local_rots = np.asarray(local_rots, dtype=np.float64)
    if local_rots.ndim != 4 or local_rots.shape[1:] != (NUM_JOINTS, 3, 3):
        raise ValueError(f"local_rots must be (T,24,3,3), got {local_rots.shape}")
    glob, _ = forward_kinematics(local_rots)
    frame = np.asarray(frame, dtype=np.float64)
    g_arm = frame @ glob @ frame.T  # (T,24,3,3) global rotations in armature space
    anc = np.asarray(ancestors)
    g_anc = np.where((anc >= 0)[None, :, None, None], g_arm[:, np.maximum(anc, 0)], np.eye(3))
    b = np.asarray(rest_rots, dtype=np.float64)
    bt = np.swapaxes(b, -1, -2)
    basis = bt @ np.swapaxes(g_anc, -1, -2) @ g_arm @ b
    return make_continuous(matrix_to_quat(basis), axis=0)


def root_bone_locations(trans, root_rest_rot, frame=SMPL_TO_BLENDER, scale=1.0):
    """SMPL root translation (T,3) -> the root pose bone's `location` (T,3) in its rest frame.

    The posed root head then sits at its rest head + scale * frame @ trans (armature space), which
    for this project's armature is SMPL_TO_BLENDER @ (REST_OFFSETS[0] + trans), i.e. numpy FK.
    """
    trans = np.asarray(trans, dtype=np.float64)
    if trans.ndim != 2 or trans.shape[1] != 3:
        raise ValueError(f"trans must be (T,3), got {trans.shape}")
    arm = scale * trans @ np.asarray(frame, dtype=np.float64).T
    return arm @ np.asarray(root_rest_rot, dtype=np.float64)  # B^T v for each row

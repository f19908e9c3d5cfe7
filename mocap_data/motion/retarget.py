"""Retarget any source skeleton to SMPL's 24 joints (docs/references.md#smpl-skeleton frame: +x left, +y up, +z forward).

Method (docs/skeleton-map.md explains it for users):
1. Convert the source to metres and find the axis change A (source world -> SMPL world) from a
   reference pose: "up" is the world axis nearest the hips-to-neck direction, "left" the horizontal
   axis nearest the right-to-left hip direction (rest.py: which pose is the reference, A-pose arms
   raised to horizontal, the axes of a clip without one).
2. In the reference pose the SMPL global rotation Q_j of every bone is built as a twist-free chain:
   the pelvis from the hip line and the vertical, every other bone by the minimal rotation that
   turns its parent-carried SMPL rest direction onto the source segment direction.
   A reference that is a T-pose therefore maps to near-identity.
3. Every frame, bone j takes the source frame of its driver joint k relative to the reference,
   G_j = A G_k(t) G_k(ref)^T A^T Q_j (twist included), then the minimal "swing fix" that lays the
   SMPL bone exactly along the source segment. Directions thus follow the source exactly where one
   SMPL bone matches one source segment, and twist comes from the source's own joint frames. The
   forearm (SMPL elbow) takes its twist from the source wrist/hand frame, because rigs such as the
   CMU ASF carry pronation in the wrist; limb bones follow the frame that carries their segment (the
   parent of the next mapped joint), so in-chain twist bones keep their share.
4. SMPL joints without a source joint: an unmapped spine1/2/3 is the slerp of its mapped neighbours
   along the chain (above the highest mapped one: the frame of the source neck's parent); an unmapped collar, and always the feet and hands (10, 11, 22, 23), get an identity
   local rotation; an unmapped wrist copies the forearm.
5. Root translation: the SMPL hip midpoint follows the source hip midpoint, scaled by
   SMPL leg length / source leg length so strides fit the SMPL body.
"""
from dataclasses import dataclass

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import global_to_local
from gaip_mocap.gaip_blender.rotations import matrix_to_axis_angle, matrix_to_quat, quat_to_matrix, slerp
from gaip_mocap.gaip_blender.skeleton import PARENTS, REST_OFFSETS, rest_joints
from .geometry import frame_from, rotation_between
from .maps import UNITS
from .rest import choose_reference, detect_axes, looks_like_tpose, raise_arms, read_rest_file  # noqa: F401

MAIN_CHILD = {1: 4, 2: 5, 3: 6, 4: 7, 5: 8, 6: 9, 7: 10, 8: 11, 9: 12, 12: 15, 13: 16, 14: 17,
              16: 18, 17: 19, 18: 20, 19: 21, 20: 22, 21: 23}
SPINE_CHAIN = (0, 3, 6, 9, 12)
ALWAYS_IDENTITY = (10, 11, 22, 23)
SMPL_REST = rest_joints()
SMPL_LEG = float(np.linalg.norm(REST_OFFSETS[4]) + np.linalg.norm(REST_OFFSETS[7]))
# limb joints driven by the frame that carries their segment (the parent of the next mapped joint),
# so in-chain twist and roll bones between mapped joints keep the twist they take
LIMBS = (1, 2, 4, 5, 7, 8, 13, 14, 16, 17)


@dataclass
class RetargetResult:
    local_rots: np.ndarray   # (T,24,3,3)
    trans: np.ndarray        # (T,3) metres, SMPL convention (pelvis = REST_OFFSETS[0] + trans)
    fps: float
    axes: np.ndarray         # A: source world -> SMPL world
    units_to_m: float
    stride_scale: float
    reference: str           # "zero", "frame N" or "synthesized"
    smpl_index: list         # SMPL joint -> source joint index or None
    ref_imu_max_deg: float = 0.0  # largest global rotation of an IMU joint in the reference pose
    src_glob: np.ndarray = None  # (T,J,3,3) source global rotations in SMPL axes (keep=True)
    src_pos: np.ndarray = None   # (T,J,3) source joint positions in SMPL axes, metres (keep=True)
    drivers: dict = None         # SMPL joint -> source joint whose frame it follows


def detect_units(src, smap, idx):
    if smap.units != "auto":
        return UNITS.get(smap.units, smap.units) if isinstance(smap.units, str) else float(smap.units)
    if src.units_to_m is not None:
        return src.units_to_m
    _, pos = src.rest_pose()
    pos = pos[0]
    leg = np.mean([np.linalg.norm(pos[idx[h]] - pos[idx[k]]) + np.linalg.norm(pos[idx[k]] - pos[idx[a]])
                   for h, k, a in ((1, 4, 7), (2, 5, 8))])
    for lo, hi, unit in ((0.3, 1.5, 1.0), (30, 150, 0.01), (300, 1500, 0.001), (12, 30, 0.0254)):
        if lo <= leg <= hi:
            return unit
    raise InputError(f"cannot tell the length unit: hip-to-ankle is {leg:.4g} file units; "
                     "set \"units\" in a skeleton map", path=src.path)


def _targets(idx):
    """SMPL joint -> (source a, source b) whose segment the SMPL bone j -> main child must follow."""
    out = {}
    for j, c in MAIN_CHILD.items():
        if idx[j] is None or j in ALWAYS_IDENTITY:
            continue
        if j in (3, 6, 9):
            nxt = next(n for n in SPINE_CHAIN[SPINE_CHAIN.index(j) + 1:] if idx[n] is not None)
            b = idx[nxt]
        else:
            b = idx[c]
        if b is not None and b != idx[j]:
            out[j] = (idx[j], b)
    return out


def _drivers(idx, targets, parents):
    """SMPL joint -> source joint whose global frame gives its twist."""
    drv = {}
    for j in range(24):
        if j in ALWAYS_IDENTITY or idx[j] is None:
            continue
        drv[j] = idx[j]
    for j in LIMBS:
        if j in targets:
            a, b = targets[j]
            if parents[b] != a and _is_below(parents, parents[b], a):
                drv[j] = int(parents[b])
    for elbow, wrist in ((18, 20), (19, 21)):
        if idx[wrist] is not None:
            drv[elbow] = idx[wrist]
    # spine joints above the highest mapped one (the map lacks the chest) take the frame that carries
    # the source spine up to the neck, not a blend towards the neck's own bend
    top = max((j for j in (3, 6, 9) if idx[j] is not None), key=SPINE_CHAIN.index, default=0)
    for j in (3, 6, 9):
        if SPINE_CHAIN.index(j) > SPINE_CHAIN.index(top):
            drv[j] = int(parents[idx[12]])
    return drv


def _is_below(parents, j, ancestor):
    while j >= 0:
        if j == ancestor:
            return True
        j = parents[j]
    return False


def reference_rotations(pos_ref, idx, targets):
    """SMPL global rotations Q (24,3,3) for the reference pose (pos_ref in SMPL axes).

    The pelvis comes from the hip line and the vertical; each limb bone (and the neck) by the
    minimal rotation, from the pelvis frame, that turns its SMPL rest direction onto the source
    segment; the spine and the head keep the pelvis frame and wrists the forearm's. A T-pose reference
    therefore maps to near-identity globals.
    """
    q = np.empty((24, 3, 3))
    up = np.array([0.0, 1.0, 0.0])
    f_src = frame_from(pos_ref[idx[1]] - pos_ref[idx[2]], up)
    f_smpl = frame_from(SMPL_REST[1] - SMPL_REST[2], up)
    q[:] = f_src @ f_smpl.T
    for j in range(1, 24):
        if j in targets and j not in (3, 6, 9):
            a, b = targets[j]
            d = SMPL_REST[MAIN_CHILD[j]] - SMPL_REST[j]
            q[j] = rotation_between(q[0] @ d, pos_ref[b] - pos_ref[a]) @ q[0]
    q[20], q[21] = q[18], q[19]
    return q


def _swing_fix(g, d, v):
    """Rotate frames g (T,3,3) so that g @ d lies along v (T,3)."""
    return rotation_between(g @ d, v) @ g


def _slerp_mats(a, b, t):
    qa, qb = matrix_to_quat(a), matrix_to_quat(b)
    return quat_to_matrix(slerp(qa, qb, t))


def retarget(src, smap, keep=False):
    idx, marks = smap.resolve(src.names, src.path)
    k = detect_units(src, smap, idx)
    src = src.scaled(k)
    glob, pos = src.fk()
    rest_g, rest_p = src.rest_pose()
    T = glob.shape[0]

    ref = choose_reference(glob, pos, rest_g[0], rest_p[0], idx, src.parents, smap, src.path,
                           rest_file=read_rest_file(smap, src.names, k) if smap.rest_file else None)
    A, ref_name = ref.axes, ref.name

    gw = np.einsum("ij,tkjl->tkil", A, glob)   # A @ G
    pw = pos @ A.T
    targets = _targets(idx)
    drivers = _drivers(idx, targets, src.parents)
    if ref_name == "synthesized":
        from .synth_tpose import synthesize_constants
        consts = synthesize_constants(gw, pw, idx, targets, drivers, SMPL_REST, MAIN_CHILD)
        ref_max = float("nan")
    else:
        ref_g, ref_p = raise_arms(ref.glob, ref.pos, idx, src.parents, A)
        ref_gw = A @ ref_g
        ref_pw = ref_p @ A.T
        q = reference_rotations(ref_pw, idx, targets)
        consts = {j: ref_gw[kk].T @ q[j] for j, kk in drivers.items()}  # source-local -> SMPL bone
        imu = [18, 19, 4, 5, 15, 0]
        ref_max = float(np.degrees(np.max(np.linalg.norm(matrix_to_axis_angle(q[imu]), axis=-1))))

    out = np.empty((T, 24, 3, 3))
    done = np.zeros(24, bool)
    for j in range(24):
        if j in drivers:
            g = gw[:, drivers[j]] @ consts[j]
            if j in targets and j not in (3, 6, 9):
                a, b = targets[j]
                g = _swing_fix(g, SMPL_REST[MAIN_CHILD[j]] - SMPL_REST[j], pw[:, b] - pw[:, a])
            out[:, j] = g
            done[j] = True
    for j in (3, 6, 9):
        if not done[j]:
            chain = SPINE_CHAIN
            i = chain.index(j)
            lo = next(n for n in reversed(chain[:i]) if done[n])
            hi = next(n for n in chain[i + 1:] if done[n])
            frac = (chain.index(j) - chain.index(lo)) / (chain.index(hi) - chain.index(lo))
            out[:, j] = _slerp_mats(out[:, lo], out[:, hi], frac)
            done[j] = True
    # one trunk swing, shared by spine1-3, lays SMPL spine1 -> neck along the source spine
    low = next((idx[j] for j in (3, 6, 9) if idx[j] is not None), None)
    src_low = 0.5 * (pw[:, idx[1]] + pw[:, idx[2]]) if low is None else pw[:, low]
    o = REST_OFFSETS
    chain = (np.einsum("tij,j->ti", out[:, 3], o[6]) + np.einsum("tij,j->ti", out[:, 6], o[9])
             + np.einsum("tij,j->ti", out[:, 9], o[12]))
    fix = rotation_between(chain, pw[:, idx[12]] - src_low)
    for j in (3, 6, 9):
        out[:, j] = fix @ out[:, j]
    for j in range(24):
        if not done[j]:
            out[:, j] = out[:, PARENTS[j]]
    local = global_to_local(out)

    leg_src = np.mean([np.linalg.norm(rest_p[0, idx[h]] - rest_p[0, idx[kn]]) +
                       np.linalg.norm(rest_p[0, idx[kn]] - rest_p[0, idx[a]])
                       for h, kn, a in ((1, 4, 7), (2, 5, 8))])
    s = SMPL_LEG / leg_src
    hips_src = 0.5 * (pw[:, idx[1]] + pw[:, idx[2]])
    hips_rest = 0.5 * (SMPL_REST[1] + SMPL_REST[2]) - SMPL_REST[0]
    pelvis = s * hips_src - out[:, 0] @ hips_rest
    trans = pelvis - REST_OFFSETS[0]
    res = RetargetResult(local_rots=local, trans=trans, fps=src.fps, axes=A, units_to_m=k,
                         stride_scale=s, reference=ref_name, smpl_index=idx,
                         ref_imu_max_deg=ref_max, drivers=drivers)
    if keep:
        res.src_glob, res.src_pos = gw, pw
    return res

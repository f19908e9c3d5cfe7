"""Re-express a clip we retarget correctly in other rig conventions, as real BVH text.

Same motion, same skeleton; only how the file says it changes. A rig is the SourceMotion a reader
returns (names, parents, offsets, local rotations, root positions). With per-joint constants C_j
(the joint's new axes in its old frame) and a world change W, the re-expressed rig has globals
G'_j = W G_j C_j, offsets C_parent^T o_j, local rotations C_parent^T R_j C_j (the root: W R_0 C_0),
so every joint sits where it sat and every bone turns as it turned.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from gaip_mocap.gaip_blender.rotations import (axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_quat,
                                               normalize, quat_to_matrix, slerp)
from gaip_mocap.mocap_data.motion.geometry import frame_from
from gaip_mocap.mocap_data.motion.source import SourceMotion

AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}


@dataclass
class Rig:
    motion: SourceMotion
    fps: float
    six_channels: bool = False
    channel_order: str = "ZXY"
    dropped_frames: int = 0          # frames of the original missing at the start
    added_frames: int = 0            # frames prepended (not in the original)
    renames: dict = field(default_factory=dict)   # original joint name -> name in this rig
    removed: tuple = ()              # original joints this rig lacks

    @property
    def names(self):
        return self.motion.names

    def is_end(self, j):
        return self.names[j].endswith("_end") and not self.motion.children(j)


def from_source(src):
    m = replace(src, local_rots=src.local_rots.copy(), root_pos=src.root_pos.copy(),
                offsets=src.offsets.copy(), joint_pos_override={})
    return Rig(motion=m, fps=float(src.fps))


# ---------------------------------------------------------------- helpers
def _euler(m, order):
    """Intrinsic angles (radians, ...,3) with m = R_order[0] R_order[1] R_order[2]."""
    i, j, k = ("XYZ".index(a) for a in order)
    e = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    b = np.arcsin(np.clip(e * m[..., i, k], -1.0, 1.0))
    a = np.arctan2(-e * m[..., j, k], m[..., k, k])
    c = np.arctan2(-e * m[..., i, j], m[..., i, i])
    return np.stack([a, b, c], axis=-1)


def rest_globals(rig):
    g, p = rig.motion.rest_pose()
    return g[0], p[0]


def main_child(rig, j):
    """The child continuing the chain: the one along the joint's own offset (the root: largest subtree)."""
    kids = rig.motion.children(j)
    if not kids:
        return None
    if rig.motion.parents[j] < 0:
        return max(kids, key=lambda c: _subtree_size(rig, c))
    own = normalize(rig.motion.offsets[j])
    return max(kids, key=lambda c: float(normalize(rig.motion.offsets[c]) @ own)
               if np.linalg.norm(rig.motion.offsets[c]) > 1e-9 else -2.0)


def _subtree_size(rig, j):
    return 1 + sum(_subtree_size(rig, c) for c in rig.motion.children(j))


def reorient(rig, consts, world=np.eye(3)):
    """Apply per-joint constants (J,3,3) and a world change (3,3); see the module docstring."""
    m = rig.motion
    C = np.asarray(consts)
    local = m.local_rots.copy()
    offsets = m.offsets.copy()
    for j, p in enumerate(m.parents):
        if p < 0:
            local[:, j] = world @ m.local_rots[:, j] @ C[j]
            offsets[j] = world @ m.offsets[j]
        else:
            local[:, j] = C[p].T @ m.local_rots[:, j] @ C[j]
            offsets[j] = C[p].T @ m.offsets[j]
    root = m.root_pos @ world.T
    return replace(rig, motion=replace(m, local_rots=local, offsets=offsets, root_pos=root))


# ---------------------------------------------------------------- conventions
def bones_along(rig, axis="+x", roll="anatomical", seed=0):
    """Every joint's `axis` along its bone at rest (Maya-style joint orients baked into the channels).

    roll "anatomical": the next local axis (y after x, z after y) points forward, or up where the bone
    points forward (feet); "random": any roll about the bone.
    """
    g, p = rest_globals(rig)
    m = rig.motion
    up = np.array([0.0, 1.0, 0.0])
    fwd = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(seed)
    k, s = AXES[axis]
    k2 = (k + 1) % 3
    C = np.broadcast_to(np.eye(3), (len(m.names), 3, 3)).copy()
    for j in range(len(m.names)):
        c = main_child(rig, j)
        if c is None:
            continue
        d = normalize(p[c] - p[j]) if np.linalg.norm(p[c] - p[j]) > 1e-9 else up
        sec = up if abs(d @ fwd) > 0.7 else fwd
        f = frame_from(d, sec)                     # columns: bone, secondary, third (world)
        if roll == "random":
            f = axis_angle_to_matrix(d * rng.uniform(-np.pi, np.pi)) @ f
        new = np.empty((3, 3))                     # columns: where the new local x, y, z point (world)
        new[:, k] = s * f[:, 0]
        new[:, k2] = f[:, 1]
        new[:, 3 - k - k2] = np.cross(new[:, (3 - k - k2 + 1) % 3], new[:, (3 - k - k2 + 2) % 3])
        C[j] = g[j].T @ new
    return reorient(rig, C)


def z_up(rig, metres_per_unit=None):
    """World +y -> +z (Blender-style: offsets and channels in Z-up), lengths in centimetres."""
    W = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    out = reorient(rig, np.broadcast_to(W.T, (len(rig.names), 3, 3)), world=W)
    if metres_per_unit is not None:
        out = replace(out, motion=out.motion.scaled(metres_per_unit * 100.0))
    return out


def a_pose(rig, left_arm, right_arm, degrees=45.0):
    """Zero channels become an A-pose: the arms (from these joints down) hang `degrees` below horizontal."""
    C = np.broadcast_to(np.eye(3), (len(rig.names), 3, 3)).copy()
    for root, sign in ((left_arm, -1.0), (right_arm, 1.0)):
        pose = axis_angle_to_matrix(np.array([0.0, 0.0, sign * np.radians(degrees)]))
        for j in _subtree(rig, rig.names.index(root)):
            C[j] = pose.T
    return reorient(rig, C)


def _subtree(rig, j):
    out = [j]
    for c in rig.motion.children(j):
        out += _subtree(rig, c)
    return out


def six_channels(rig):
    return replace(rig, six_channels=True)


def drop_leading(rig, n):
    m = rig.motion
    return replace(rig, motion=replace(m, local_rots=m.local_rots[n:], root_pos=m.root_pos[n:]),
                   dropped_frames=rig.dropped_frames + n)


def prepend_rest(rig):
    """A first frame with every channel of the original zero (its T-pose), at the first frame's root."""
    m = rig.motion
    eye = np.broadcast_to(np.eye(3), (1,) + m.local_rots.shape[1:])
    return replace(rig, motion=replace(m, local_rots=np.concatenate([eye, m.local_rots]),
                                       root_pos=np.concatenate([m.root_pos[:1], m.root_pos])),
                   added_frames=rig.added_frames + 1)


def resample_rig(rig, fps):
    m = rig.motion
    T = m.local_rots.shape[0]
    x = np.arange(int(np.floor((T - 1) / rig.fps * fps + 1e-6)) + 1) * (rig.fps / fps)
    i0 = np.minimum(np.floor(x + 1e-9).astype(int), T - 1)
    i1 = np.minimum(i0 + 1, T - 1)
    w = (x - i0)[:, None]
    q = matrix_to_quat(m.local_rots)
    local = quat_to_matrix(slerp(q[i0], q[i1], np.broadcast_to(w, (len(x), q.shape[1]))))
    root = m.root_pos[i0] * (1 - w) + m.root_pos[i1] * w
    return replace(rig, motion=replace(m, local_rots=local, root_pos=root, fps=float(fps)), fps=float(fps))


def insert_twist_bone(rig, joint, child, share=0.5, at=0.5, name=None):
    """A joint between `joint` and `child`, `at` of the way along, that takes `share` of the twist of
    `joint` about the bone (in-chain roll bones as game and Maya rigs have them)."""
    m = rig.motion
    j, c = m.names.index(joint), m.names.index(child)
    assert m.parents[c] == j
    axis = normalize(m.offsets[c])
    R = m.local_rots[:, j]
    aa = matrix_to_axis_angle(R)
    # swing-twist: R = S @ Tw(theta about axis), theta from the quaternion's component along the axis
    q = matrix_to_quat(R)
    theta = 2.0 * np.arctan2(q[:, 1:] @ axis, q[:, 0])
    del aa
    tw_keep = axis_angle_to_matrix(np.outer(-share * theta, axis))
    new_j = R @ tw_keep                                  # joint keeps (1 - share) of its twist
    new_t = axis_angle_to_matrix(np.outer(share * theta, axis))
    name = name or f"{joint}Twist"
    at_index = c
    names = m.names[:at_index] + [name] + m.names[at_index:]
    old_to_new = [i if i < at_index else i + 1 for i in range(len(m.names))]
    parents = [old_to_new[p] if p >= 0 else -1 for p in m.parents]
    parents = parents[:at_index] + [old_to_new[j]] + parents[at_index:]
    parents[old_to_new[c]] = at_index
    offsets = list(m.offsets)
    offsets = offsets[:at_index] + [at * m.offsets[c]] + offsets[at_index:]
    offsets[old_to_new[c]] = (1 - at) * m.offsets[c]
    local = np.insert(m.local_rots, at_index, new_t, axis=1)
    local[:, old_to_new[j]] = new_j
    return replace(rig, motion=replace(m, names=names, parents=np.array(parents), offsets=np.array(offsets),
                                       local_rots=local))


def remove_joint(rig, name):
    """Drop a joint from the chain: its children hang from its parent and take its rotation."""
    m = rig.motion
    r = m.names.index(name)
    p = m.parents[r]
    keep = [i for i in range(len(m.names)) if i != r]
    new_index = {old: k for k, old in enumerate(keep)}
    local = m.local_rots.copy()
    offsets = m.offsets.copy()
    parents = m.parents.copy()
    for c in m.children(r):
        local[:, c] = m.local_rots[:, r] @ m.local_rots[:, c]
        offsets[c] = m.offsets[r] + m.offsets[c]   # rest composition (the rest rotation is the identity)
        parents[c] = p
    motion = replace(m, names=[m.names[i] for i in keep],
                     parents=np.array([new_index[parents[i]] if parents[i] >= 0 else -1 for i in keep]),
                     offsets=offsets[keep], local_rots=local[:, keep])
    return replace(rig, motion=motion, removed=rig.removed + (name,))


def prune(rig, keep):
    """Keep only the joints named in `keep` (and their end sites); others go, composed into children."""
    out = rig
    for name in list(rig.names)[::-1]:
        if name in keep or name not in out.names:
            continue
        j = out.names.index(name)
        if not out.motion.children(j) and name.endswith("_end") and out.names[out.motion.parents[j]] in keep:
            continue
        out = _drop_subtree(out, name) if not _keeps_below(out, j, keep) else remove_joint(out, name)
    return replace(out, removed=())


def _keeps_below(rig, j, keep):
    return any(rig.names[k] in keep for k in _subtree(rig, j)[1:])


def _drop_subtree(rig, name):
    m = rig.motion
    j = m.names.index(name)
    gone = set(_subtree(rig, j))
    parent = m.parents[j]
    keep = [i for i in range(len(m.names)) if i not in gone]
    new_index = {old: k for k, old in enumerate(keep)}
    motion = replace(m, names=[m.names[i] for i in keep],
                     parents=np.array([new_index[m.parents[i]] if m.parents[i] >= 0 else -1 for i in keep]),
                     offsets=m.offsets[keep], local_rots=m.local_rots[:, keep])
    out = replace(rig, motion=motion)
    # the parent keeps an end site where the dropped chain started, so it still has a bone
    pname = m.names[parent]
    if not out.motion.children(out.names.index(pname)):
        out = _add_end(out, pname, m.offsets[j])
    return out


def _add_end(rig, name, offset):
    m = rig.motion
    j = m.names.index(name)
    at = j + 1
    names = m.names[:at] + [f"{name}_end"] + m.names[at:]
    parents = [p + (p >= at) if p >= 0 else -1 for p in m.parents]
    parents = parents[:at] + [j] + parents[at:]
    offsets = np.insert(m.offsets, at, offset, axis=0)
    local = np.insert(m.local_rots, at, np.eye(3), axis=1)
    return replace(rig, motion=replace(m, names=names, parents=np.array(parents), offsets=offsets,
                                       local_rots=local))


def rename(rig, mapping):
    m = rig.motion
    names = [mapping.get(n, n) for n in m.names]
    names = [mapping.get(n[:-4], n[:-4]) + "_end" if n.endswith("_end") and n[:-4] in mapping else n
             for n in names]
    return replace(rig, motion=replace(m, names=names), renames={**rig.renames, **mapping})


# ---------------------------------------------------------------- writing
def bvh_text(rig):
    m = rig.motion
    out = ["HIERARCHY"]
    chans = []

    def emit(j, depth):
        ind = "  " * depth
        end = rig.is_end(j)
        if end:
            out.append(f"{ind}End Site")
        else:
            out.append(f"{ind}{'ROOT' if m.parents[j] < 0 else 'JOINT'} {m.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}  OFFSET " + " ".join(f"{v:.6f}" for v in m.offsets[j]))
        if not end:
            pos = m.parents[j] < 0 or rig.six_channels
            names = ([f"{a}position" for a in "XYZ"] if pos else []) + [f"{a}rotation" for a in rig.channel_order]
            out.append(f"{ind}  CHANNELS {len(names)} " + " ".join(names))
            chans.append((j, pos))
        for c in m.children(j):
            emit(c, depth + 1)
        out.append(f"{ind}}}")

    emit(0, 0)
    T = m.local_rots.shape[0]
    cols = []
    for j, pos in chans:
        if pos:
            cols.append(m.root_pos if m.parents[j] < 0 else np.broadcast_to(m.offsets[j], (T, 3)))
        cols.append(np.degrees(_euler(m.local_rots[:, j], rig.channel_order)))
    data = np.concatenate(cols, axis=1)
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / rig.fps:.8f}"]
    out += [" ".join(f"{v:.6f}" for v in row) for row in data]
    return "\n".join(out) + "\n"


def write_bvh(rig, path):
    path.write_text(bvh_text(rig), encoding="latin-1")
    return path


def rest_rig(rig):
    """One frame of `rig`'s skeleton with every channel zero: the original's T-pose, before conventions."""
    m = rig.motion
    eye = np.broadcast_to(np.eye(3), (1,) + m.local_rots.shape[1:]).copy()
    return replace(rig, motion=replace(m, local_rots=eye, root_pos=m.root_pos[:1].copy()))

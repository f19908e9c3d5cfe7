"""Re-express a clip we retarget correctly in other rig conventions, as real BVH text.

Same motion, same skeleton; only how the file says it changes. A rig is the SourceMotion a reader
returns (names, parents, offsets, local rotations, root positions). With per-joint constants C_j
(the joint's new axes in its old frame) and a world change W, the re-expressed rig has globals
G'_j = W G_j C_j, offsets C_parent^T o_j, local rotations C_parent^T R_j C_j (the root: W R_0 C_0),
so every joint sits where it sat and every bone turns as it turned.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, matrix_to_quat, normalize, quat_to_matrix, slerp
from gaip_mocap.mocap_data.motion.geometry import frame_from
from gaip_mocap.mocap_data.motion.source import SourceMotion

AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}


@dataclass
class Rig:
    motion: SourceMotion
    fps: float
    six_channels: bool = False
    channel_order: str = "ZXY"
    times: np.ndarray = None         # (T,) time of each frame in the original clip (s); nan: not in it

    @property
    def names(self):
        return self.motion.names

    def is_end(self, j):
        return self.names[j].endswith("_end") and not self.motion.children(j)


def from_source(src):
    m = replace(src, local_rots=src.local_rots.copy(), root_pos=src.root_pos.copy(),
                offsets=src.offsets.copy(), joint_pos_override={})
    return Rig(motion=m, fps=float(src.fps), times=np.arange(src.num_frames) / float(src.fps))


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


def insert_rest(rig, at=0):
    """A frame with every channel of the original zero (its T-pose) at index `at`, at that frame's root."""
    m = rig.motion
    eye = np.broadcast_to(np.eye(3), (1,) + m.local_rots.shape[1:])
    return replace(rig, motion=replace(m, local_rots=np.insert(m.local_rots, at, eye, axis=0),
                                       root_pos=np.insert(m.root_pos, at, m.root_pos[at], axis=0)),
                   times=np.insert(rig.times, at, np.nan))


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
    times = rig.times[i0] * (1 - w[:, 0]) + rig.times[i1] * w[:, 0]
    return replace(rig, motion=replace(m, local_rots=local, root_pos=root, fps=float(fps)), fps=float(fps),
                   times=times)


def insert_twist_bone(rig, joint, child, share=0.5, at=0.5, name=None):
    """A joint between `joint` and `child`, `at` of the way along, that takes `share` of the twist of
    `joint` about the bone (in-chain roll bones as game and Maya rigs have them)."""
    m = rig.motion
    j, c = m.names.index(joint), m.names.index(child)
    assert m.parents[c] == j
    axis = normalize(m.offsets[c])
    R = m.local_rots[:, j]
    # swing-twist: R = S @ Tw(theta about axis), theta from the quaternion's component along the axis
    q = matrix_to_quat(R)
    theta = 2.0 * np.arctan2(q[:, 1:] @ axis, q[:, 0])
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
    return replace(rig, motion=motion)


def prune(rig, keep, ends=None):
    """Keep only the joints named in `keep` (and end sites); others go, composed into their children.

    ends: {kept joint: dropped child} puts the end site a joint gets, once all its children are gone,
    where that child was (a hand's end site where the middle finger started).
    """
    ends = ends or {}
    at = {name: rig.motion.offsets[j] for j, name in enumerate(rig.names)}
    out = rig
    for name in list(rig.names)[::-1]:
        if name in keep or name not in out.names:
            continue
        j = out.names.index(name)
        if not out.motion.children(j) and name.endswith("_end") and out.names[out.motion.parents[j]] in keep:
            continue
        if _keeps_below(out, j, keep):
            out = remove_joint(out, name)
            continue
        parent = out.names[out.motion.parents[j]]
        out = _drop_subtree(out, name)
        if not out.motion.children(out.names.index(parent)):
            out = _add_end(out, parent, at[ends.get(parent, name)])
    return out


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
    return replace(rig, motion=motion)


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
    return replace(rig, motion=replace(m, names=names))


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
    return replace(rig, motion=replace(m, local_rots=eye, root_pos=m.root_pos[:1].copy()), times=np.zeros(1))


# ---------------------------------------------------------------- the conventions
@dataclass
class Convention:
    """How a rig from elsewhere says the same motion. `shape` (skeleton, axes, channels) applies to
    the clip and to its bind pose, `timing` (frames) to the clip only, before `shape`."""
    name: str
    shape: object = None
    timing: object = None
    source: str = "daz"                        # which fixture: "daz" or "hdm05"
    map_changes: dict = field(default_factory=dict)  # keys replaced in the original's skeleton map
    drop_joints: tuple = ()                    # SMPL joints the rig's map no longer maps
    exclude: tuple = ()                        # SMPL joints not compared (no source joint in one rig)
    bind_file: bool = False                    # write the bind pose and name it as "tpose_file"
    joint_names: object = None                 # renames the map's source joints for this rig

    def make(self, rig):
        if self.timing is not None:
            rig = self.timing(rig)
        return self.shape(rig) if self.shape is not None else rig

    def make_bind(self, rig):
        r = rest_rig(rig)
        return self.shape(r) if self.shape is not None else r


DAZ_GAME = {"hip": "pelvis", "abdomen": "spine_01", "chest": "spine_02", "neck": "neck_01", "head": "head"}
for _s in "lr":
    DAZ_GAME.update({f"{_s}Collar": f"clavicle_{_s}", f"{_s}Shldr": f"upperarm_{_s}", f"{_s}ForeArm": f"lowerarm_{_s}",
                     f"{_s}Hand": f"hand_{_s}", f"{_s}Buttock": f"hipjoint_{_s}", f"{_s}Thigh": f"thigh_{_s}",
                     f"{_s}Shin": f"calf_{_s}", f"{_s}Foot": f"foot_{_s}"})


def game_rig(rig):
    """A game rig's skeleton: no fingers or eyes (an end site where the middle finger was), game names."""
    ends = {f"{s}Hand": f"{s}Mid1" for s in "lr"}
    return rename(prune(rig, set(DAZ_GAME), ends=ends), DAZ_GAME)


def game_map(joints):
    """The daz map's joints renamed for game_rig (the hands' end sites stand in for the middle finger)."""
    out = {}
    for k, v in joints.items():
        base = v[:-4] if v.endswith("_end") else v
        if base in DAZ_GAME:
            out[k] = DAZ_GAME[base] + ("_end" if v.endswith("_end") else "")
        elif v in ("lMid1", "rMid1"):
            out[k] = f"hand_{v[0]}_end"
    return out


def _with_twist_bones(rig):
    for joint, child, share, at in (("lShldr", "lForeArm", 0.5, 0.5), ("rShldr", "rForeArm", 0.5, 0.5),
                                    ("lForeArm", "lHand", 0.6, 0.7), ("rForeArm", "rHand", 0.6, 0.7),
                                    ("lThigh", "lShin", 0.5, 0.4), ("rThigh", "rShin", 0.5, 0.4),
                                    ("lShin", "lFoot", 0.3, 0.5), ("rShin", "rFoot", 0.3, 0.5)):
        rig = insert_twist_bone(rig, joint, child, share=share, at=at)
    return rig


CONVENTIONS = [
    Convention("bones along +x, T-pose first frame", shape=lambda r: bones_along(r, "+x"), timing=insert_rest,
               map_changes={"rest": "auto"}),
    Convention("bones along -y, T-pose first frame", shape=lambda r: bones_along(r, "-y"), timing=insert_rest,
               map_changes={"rest": "auto"}),
    Convention("joint orients of any roll, T-pose first frame", shape=lambda r: bones_along(r, "+x", roll="random"),
               timing=insert_rest, map_changes={"rest": "auto"}),
    Convention("6 channels per joint", shape=six_channels),
    Convention("Z-up", shape=z_up),
    Convention("Z-up, centimetres (ASF units before)", shape=lambda r: z_up(r, 0.0254 / 0.45), source="hdm05"),
    Convention("first frame not a T-pose (T-pose at frame 10), bones along +x",
               shape=lambda r: bones_along(r, "+x"), timing=lambda r: insert_rest(r, 10),
               map_changes={"rest": {"tpose_frame": 10}}),
    Convention("A-pose rest", shape=lambda r: a_pose(r, "lShldr", "rShldr"), map_changes={"rest": "auto"}),
    Convention("twist and roll bones between mapped joints", shape=_with_twist_bones),
    Convention("missing spine joint (no chest)", shape=lambda r: remove_joint(r, "chest"),
               drop_joints=("spine3",), exclude=(6, 9)),
    Convention("missing spine joint (no abdomen)", shape=lambda r: remove_joint(r, "abdomen"),
               drop_joints=("spine1",), exclude=(3, 6)),
    Convention("24 fps", timing=lambda r: resample_rig(r, 24)),
    Convention("30 fps", timing=lambda r: resample_rig(r, 30)),
    Convention("game rig: 6 channels, bones along +x, no T-pose frame, 30 fps (bind pose file)",
               shape=lambda r: six_channels(bones_along(game_rig(r), "+x")), timing=lambda r: resample_rig(r, 30),
               bind_file=True, joint_names=game_map),
]

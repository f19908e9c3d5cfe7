"""Retarget SMPL motion onto any armature (numpy only; the Blender side is operators/retarget_rig.py).

A *bone map* says, per SMPL joint, which bone of the target to key (`key`) and which bone shows the
body segment that joint rotates (`segment`; the same bone on plain rigs, the ORG bone on Rigify,
whose controls are not the bones that deform).

Rest poses differ (arms down or in a T, other rolls and axes), so rotations are not copied: each
segment is matched by *direction*. With u_j the SMPL rest direction of segment j (joint j -> its
child, mapped into the armature's space by the frame A) and v_j the target's rest direction of the
same segment (segment bone head -> the child segment's head), S_j is the shortest rotation taking
v_j onto u_j, i.e. it brings the target's rest segment into SMPL's T-pose. The key bone is then
given the armature-space orientation

    W_j = G'_j S_j B_j        (G'_j = A G_j A^T: SMPL global rotation in armature space,
                               B_j: the key bone's rest orientation, bone.matrix_local)

so its segment points along G'_j u_j, exactly the SMPL segment's direction, whatever the target's
rolls or rest pose. A bone whose SMPL joint is a leaf (head, hands, toes) has no segment of its own
to aim and takes its parent's S (it keeps SMPL's local rotation relative to the parent). For a rig
without constraints between its key bones, Blender's pose rule gives the basis rotation directly:

    Q_j = B_j^T R_a^T R_j B_j       (R = G' S; a = the nearest keyed ancestor in the target's own
                                     hierarchy; bones in between stay at rest)

Rigs with constraints in the chains (Rigify) are solved through Blender's evaluation instead (the
operator sets each key bone's matrix to W_j level by level).

The root: SMPL's pelvis (floor at y = 0) is put at scale * A @ pelvis in the armature's space
(the armature's floor at its origin), scale = target leg length / SMPL leg length.
"""
import re
from dataclasses import dataclass, field

import numpy as np

from .blender_space import make_continuous
from .errors import InputError
from .fk import forward_kinematics
from .rotations import matrix_to_quat
from .skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, children, rest_joints, scheme_names

MAIN_CHILD = {0: 3, 9: 12}  # multi-child joints: the segment points at this child (as blender_space)
LEG_JOINTS = ((1, 4), (4, 7), (2, 5), (5, 8))
TRUNK_UP = (0, 12)  # pelvis -> neck: "up" of a body
SIDES = ((1, 2), (16, 17), (13, 14))  # left/right pairs that give "left" (hips first)
LIMB_SEGMENTS = {  # the segments the retarget test checks (joint -> name)
    16: "left upper arm", 17: "right upper arm", 18: "left forearm", 19: "right forearm",
    1: "left thigh", 2: "right thigh", 4: "left shin", 5: "right shin",
    3: "spine", 6: "spine", 9: "chest", 12: "neck",
}


@dataclass
class BoneMap:
    """SMPL joint index -> target bone to key, and the bone that shows the segment."""
    key: dict
    segment: dict = field(default_factory=dict)
    preset: str = "generic"
    # Bone that takes the translation (default: the key bone of the mapped joint nearest the pelvis).
    root_bone: str = ""
    # Custom properties to set on pose bones before solving (Rigify: FK on every limb).
    settings: tuple = ()

    def __post_init__(self):
        self.key = {int(j): n for j, n in self.key.items()}
        self.segment = {int(j): n for j, n in (self.segment or self.key).items()}
        for j in self.key:
            self.segment.setdefault(j, self.key[j])

    @property
    def joints(self):
        return sorted(self.key)

    def root_joint(self):
        """The mapped joint closest to the pelvis (it receives the translation)."""
        return min(self.key, key=lambda j: (_depth(j), j))


def _depth(j):
    d = 0
    while PARENTS[j] >= 0:
        j, d = PARENTS[j], d + 1
    return d


# --- presets -------------------------------------------------------------------------------------

MIXAMO = ("Hips", "LeftUpLeg", "RightUpLeg", "Spine", "LeftLeg", "RightLeg", "Spine1", "LeftFoot",
          "RightFoot", "Spine2", "LeftToeBase", "RightToeBase", "Neck", "LeftShoulder", "RightShoulder",
          "Head", "LeftArm", "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand")

# Rigify (rigify add-on, human metarig, generated): FK controls are keyed, ORG bones show the body
# (DEF bones follow them). The limbs are switched to FK (IK_FK = 1) and follow their parents
# (FK_limb_follow = 0). "torso" takes the translation; its rotation is left alone. Rigify's hip chain
# runs downwards from the torso pivot (spine_fk hangs below spine_fk.001), which the evaluated,
# closed-loop solve of operators/retarget_rig.py copes with.
_RIGIFY_KEY = {0: "spine_fk", 3: "spine_fk.001", 6: "spine_fk.002", 9: "spine_fk.003", 12: "neck", 15: "head"}
_RIGIFY_SEG = {0: "ORG-spine", 3: "ORG-spine.001", 6: "ORG-spine.002", 9: "ORG-spine.003",
               12: "ORG-spine.004", 15: "ORG-spine.006"}
for _s, _l, _r in (("L", 0, 1), ("R", 1, 0)):
    for _j, _part in ((1 + _l, "thigh"), (4 + _l, "shin"), (7 + _l, "foot"), (10 + _l, "toe"),
                      (13 + _l, "shoulder"), (16 + _l, "upper_arm"), (18 + _l, "forearm"), (20 + _l, "hand")):
        _RIGIFY_KEY[_j] = f"{_part}.{_s}" if _part == "shoulder" else f"{_part}_fk.{_s}"
        _RIGIFY_SEG[_j] = f"ORG-{_part}.{_s}"
RIGIFY_SETTINGS = tuple((f"{p}_parent.{s}", prop, value) for p in ("upper_arm", "thigh") for s in "LR"
                        for prop, value in (("IK_FK", 1.0), ("FK_limb_follow", 0.0)))

PRESET_ITEMS = (
    ("auto", "Automatic", "Recognise the rig from its bone names"),
    ("mixamo", "Mixamo", "Mixamo bones (mixamorig:Hips, …), any name prefix"),
    ("rigify", "Rigify", "A generated Rigify human rig: keys the FK controls"),
    ("smplx", "SMPL-X add-on", "Meshcapade / MPI SMPL-X add-on bones (pelvis, left_hip, …)"),
    ("smpl", "SMPL", "SMPL bone names (Pelvis, L_Hip, … or m_avg_Pelvis, …)"),
    ("generic", "Bone map", "Any armature, through the bone map (matched by name, editable)"),
)


def _prefix_map(names, wanted, required=22):
    """{joint: name} for bones named prefix + wanted[j] (one prefix for all, e.g. 'mixamorig:');
    the first `required` joints (the body without SMPL's hand ends) must all be there."""
    names = set(names)
    for pre in sorted({n[: len(n) - len(w)] for n in names for w in wanted if n.endswith(w)}, key=len):
        found = {j: pre + w for j, w in enumerate(wanted) if pre + w in names}
        if all(j in found for j in range(required)):
            return found
    return None


def preset_map(preset, bone_names):
    """The BoneMap of a preset for an armature with these bone names, or None if it does not fit."""
    names = set(bone_names)
    if preset == "mixamo":
        m = _prefix_map(names, MIXAMO)
        return BoneMap(m, preset="mixamo") if m else None
    if preset == "rigify":
        if all(n in names for n in list(_RIGIFY_KEY.values()) + list(_RIGIFY_SEG.values()) + ["torso"]):
            return BoneMap(dict(_RIGIFY_KEY), dict(_RIGIFY_SEG), preset="rigify", root_bone="torso",
                           settings=RIGIFY_SETTINGS)
        return None
    if preset == "smplx":
        m = _prefix_map(names, JOINT_NAMES)
        return BoneMap(m, preset="smplx") if m else None
    if preset == "smpl":
        for scheme in ("smpl", "fbx", "fbx_female"):
            wanted = scheme_names(scheme)
            if all(n in names for n in wanted):
                return BoneMap(dict(enumerate(wanted)), preset="smpl")
        return None
    if preset == "generic":
        return None
    raise InputError(f"unknown rig preset {preset!r}", field="preset")


def detect_preset(bone_names):
    """(preset name, BoneMap) for the first preset that fits, else ("generic", name-matched map)."""
    names = list(bone_names)
    for preset in ("rigify", "mixamo", "smplx", "smpl"):
        m = preset_map(preset, names)
        if m is not None:
            return preset, m
    return "generic", None


# --- matching by name ------------------------------------------------------------------------------

_SIDE_L = re.compile(r"(^|[^a-z])(l|left)([^a-z]|$)|^left|left$")
_SIDE_R = re.compile(r"(^|[^a-z])(r|right)([^a-z]|$)|^right|right$")
# part -> (left joint, right joint or None for the middle), most specific first
_PARTS = (
    ("forearm", (18, 19), ("forearm", "lowerarm", "elbow", "lowarm")),
    ("upperarm", (16, 17), ("upperarm", "uparm", "arm")),
    ("collar", (13, 14), ("clavicle", "collar", "shoulder")),
    ("hand", (20, 21), ("hand", "wrist")),
    ("toe", (10, 11), ("toe", "ball")),
    ("foot", (7, 8), ("foot", "ankle")),
    ("shin", (4, 5), ("shin", "calf", "knee", "lowerleg", "leg")),
    ("thigh", (1, 2), ("thigh", "upleg", "upperleg", "hip")),
)
_IGNORE = ("end", "twist", "roll", "ik", "pole", "target", "mch", "tweak", "finger", "thumb", "index",
           "middle", "ring", "pinky", "eye", "jaw", "tongue", "breast", "heel", "nub", "helper")


def _clean(name):
    base = name.rsplit(":", 1)[-1]
    return re.sub(r"(?<=[a-z])(?=[A-Z])", "_", base).lower()


def _side(clean):
    if _SIDE_L.search(clean) or clean.endswith((".l", "_l")):
        return 0
    if _SIDE_R.search(clean) or clean.endswith((".r", "_r")):
        return 1
    return None


def match_bone_names(bone_names, parents=None):
    """Automatic bone map by name: {joint: bone}. parents (name -> parent name) orders the spine.

    Recognises the usual words (hips/pelvis, spine/chest, neck, head, clavicle/shoulder, upper arm,
    forearm, hand, thigh/up leg, shin/calf/leg, foot, toe) with a side (L/R, left/right, .L/_L).
    Bones with helper words (twist, IK, end, fingers, …) are skipped. The result is a starting point
    for the editable bone map, not a guarantee.
    """
    parents = parents or {}
    found = {}
    spine = []
    for name in bone_names:
        c = _clean(name)
        words = re.sub(r"[^a-z]+", " ", c).split()
        flat = "".join(words)
        if any(w in words or (w in flat and len(w) > 3) for w in _IGNORE) or re.search(r"\d+_?end$|_end$", c):
            continue
        side = _side(c)
        body = flat
        if side is not None:  # drop side markers before looking for the part
            body = "".join(w for w in words if w not in ("l", "r", "left", "right"))
            body = re.sub(r"^(left|right)|(left|right)$", "", body)
        if side is None:
            if body in ("hips", "hip", "pelvis", "root_hips") or body.endswith(("hips", "pelvis")):
                found.setdefault(0, name)
            elif "neck" in body:
                found.setdefault(12, name)
            elif "head" in body and "top" not in body:
                found.setdefault(15, name)
            elif any(w in body for w in ("spine", "chest", "abdomen", "torso")):
                spine.append(name)
            continue
        for _part, pair, words_ in _PARTS:
            if any(w in body for w in words_):
                if _part == "upperarm" and "fore" in body:
                    continue
                if _part == "shin" and ("up" in body or "upper" in body or "thigh" in body):
                    continue
                found.setdefault(pair[side], name)
                break
    # "shoulder" is the collar when a separate upper arm exists, else the upper arm (SMPL naming)
    for collar, upper in ((13, 16), (14, 17)):
        if collar in found and upper not in found:
            found[upper] = found.pop(collar)
    if spine:
        depth = {n: _name_depth(n, parents) for n in spine}
        spine.sort(key=lambda n: (depth[n], n))
        slots = (3, 6, 9)
        picks = np.linspace(0, len(spine) - 1, num=min(3, len(spine))).round().astype(int)
        use = slots if len(picks) == 3 else ((3, 9) if len(picks) == 2 else (3,))
        for slot, k in zip(use, picks):
            found[slot] = spine[k]
    return dict(sorted(found.items()))


def _name_depth(name, parents):
    d, seen = 0, set()
    while parents.get(name) is not None and name not in seen:
        seen.add(name)
        name, d = parents[name], d + 1
    return d


# --- the solve -------------------------------------------------------------------------------------

def shortest_rotation(v, u):
    """Rotation matrix taking unit vector v onto unit vector u along the shortest arc."""
    v = v / np.linalg.norm(v)
    u = u / np.linalg.norm(u)
    c = float(np.dot(v, u))
    axis = np.cross(v, u)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)  # 180 deg about a perpendicular axis
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def shortest_rotations(v, u):
    """(T,3,3) rotations taking each v[t] onto u[t] along the shortest arc (vectorised)."""
    v = np.asarray(v, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    out = np.empty(v.shape[:-1] + (3, 3))
    for t in range(len(v)):
        out[t] = shortest_rotation(v[t], u[t])
    return out


def smpl_segment_child(j, mapped=None):
    """The joint a segment j points at (its main child), or None for a leaf.

    With `mapped` (a set of joints), walks down the main-child path to the first mapped joint, so a
    segment of a rig with fewer spine bones spans the SMPL joints it covers.
    """
    kids = children()
    c = MAIN_CHILD.get(j, kids[j][0] if kids[j] else None)
    if mapped is None:
        return c
    while c is not None and c not in mapped:
        c = MAIN_CHILD.get(c, kids[c][0] if kids[c] else None)
    return c


def _unit(v, what):
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n < 1e-9:
        raise InputError(f"{what} has zero length", field="bones")
    return v / n


def _body_axes(heads, up_joint, side):
    up = _unit(heads[up_joint] - heads[0], "pelvis -> neck")
    left = heads[side[0]] - heads[side[1]]
    left = _unit(left - up * np.dot(left, up), "right -> left")
    return np.stack([left, up, np.cross(left, up)], axis=1)


def fit_frame(heads):
    """Rotation A (SMPL frame -> armature space) and scale from mapped rest heads {joint: (3,)}.

    The body's axes (left from a left/right pair, up from pelvis to neck) are found the same way on
    the target and on SMPL's rest joints, so SMPL's own rest maps with A = identity. A is snapped to
    an exact axis permutation when within ~1 deg of one (the usual z-up or y-up rig).
    """
    if 0 not in heads:
        raise InputError("the bone map has no pelvis/hips bone", field="bones")
    up_joint = next((j for j in (12, 15, 9, 6, 3) if j in heads), None)
    side = next((p for p in SIDES if p[0] in heads and p[1] in heads), None)
    if up_joint is None or side is None:
        raise InputError("the bone map needs a spine/neck bone and a left/right pair (hips, upper arms "
                         "or collars) to tell up and left", field="bones")
    smpl_heads = dict(enumerate(rest_joints()))
    a = _body_axes(heads, up_joint, side) @ _body_axes(smpl_heads, up_joint, side).T
    snapped = np.round(a)
    if np.all(np.abs(a - snapped) < 0.02) and np.isclose(abs(np.linalg.det(snapped)), 1.0):
        a = snapped
    smpl = rest_joints()
    legs = [(p, c) for p, c in LEG_JOINTS if p in heads and c in heads]
    if legs:
        scale = sum(np.linalg.norm(heads[c] - heads[p]) for p, c in legs) / \
            sum(np.linalg.norm(smpl[c] - smpl[p]) for p, c in legs)
    else:
        scale = np.linalg.norm(heads[up_joint] - heads[0]) / np.linalg.norm(smpl[up_joint] - smpl[0])
    return a, float(scale)


class RetargetPlan:
    """Everything about one target rig that does not change over a take.

    bone_map: BoneMap. rest: {bone name: (4,4) matrix_local} for every key and segment bone.
    parents: {bone name: parent name or None} of the whole armature (for the analytic solve).
    """

    def __init__(self, bone_map, rest, parents):
        self.map = bone_map
        missing = sorted({n for n in list(bone_map.key.values()) + list(bone_map.segment.values())
                          + ([bone_map.root_bone] if bone_map.root_bone else []) if n not in rest})
        if missing:
            raise InputError(f"bones not in the armature: {', '.join(missing)}", field="bone map")
        self.joints = bone_map.joints
        rest = {n: np.asarray(m, dtype=np.float64) for n, m in rest.items()}
        seg_heads = {j: rest[bone_map.segment[j]][:3, 3] for j in self.joints}
        self.frame, self.scale = fit_frame(seg_heads)
        smpl = rest_joints()
        mapped = set(self.joints)
        s, dirs = {}, {}
        self.spans = []
        for j in sorted(self.joints, key=_depth):
            c = smpl_segment_child(j, mapped)
            if c is not None and c != smpl_segment_child(j):
                self.spans.append((j, c))
            if c is None:  # leaf: keep the parent's alignment (SMPL's local rotation stays)
                p = PARENTS[j]
                while p >= 0 and p not in s:
                    p = PARENTS[p]
                s[j] = s[p] if p >= 0 else np.eye(3)
                continue
            u = self.frame @ _unit(smpl[c] - smpl[j], f"SMPL segment {JOINT_NAMES[j]}")
            v = _unit(seg_heads[c] - seg_heads[j], f"segment {bone_map.segment[j]!r} -> "
                                                   f"{bone_map.segment[c]!r}")
            s[j] = shortest_rotation(v, u)
            dirs[j] = v
        # (index in joints, joint, mapped child, target rest direction) of segments spanning joints
        self.spans = [(self.joints.index(j), j, c, dirs[j]) for j, c in self.spans]
        self.align = np.array([s[j] for j in self.joints])                   # (n,3,3)
        self.key_names = [bone_map.key[j] for j in self.joints]
        self.key_rest = np.array([rest[n][:3, :3] for n in self.key_names])  # (n,3,3)
        self.seg_names = [bone_map.segment[j] for j in self.joints]
        self.seg_rest = np.array([rest[n][:3, :3] for n in self.seg_names])
        self.root = bone_map.root_joint()
        self.root_index = self.joints.index(self.root)
        self.root_bone = bone_map.root_bone or bone_map.key[self.root]
        root_key = rest[bone_map.key[self.root]]
        self.root_key_head = root_key[:3, 3].copy()
        self.root_seg_head = seg_heads[self.root].copy()
        index = {n: i for i, n in enumerate(self.key_names)}
        self.ancestors = np.full(len(self.joints), -1)
        for i, name in enumerate(self.key_names):
            p, seen = parents.get(name), set()
            while p is not None and p not in index and p not in seen:
                seen.add(p)
                p = parents.get(p)
            self.ancestors[i] = index.get(p, -1) if p is not None else -1

    def world_rotations(self, local_rots):
        """(T,24,3,3) SMPL local rotations -> (T,n,3,3) R_j = G'_j S_j (armature space, per key bone)."""
        local_rots = np.asarray(local_rots, dtype=np.float64)
        if local_rots.ndim != 4 or local_rots.shape[1:] != (NUM_JOINTS, 3, 3):
            raise InputError(f"SMPL rotations must be (T,24,3,3), got {local_rots.shape}", field="local_rots")
        glob, pos = forward_kinematics(local_rots)
        a = self.frame
        r = a @ glob[:, self.joints] @ a.T @ self.align
        # A segment that spans several SMPL joints (a rig with fewer spine bones) is swung onto the
        # posed direction towards its mapped child; for a direct child this is the identity.
        for i, j, c, v in self.spans:
            d = (pos[:, c] - pos[:, j]) @ a.T
            cur = r[:, i] @ v
            r[:, i] = shortest_rotations(cur, d) @ r[:, i]
        return r

    def key_matrices(self, local_rots):
        """(T,n,3,3) armature-space orientations W_j = R_j B_j the key bones must take."""
        return self.world_rotations(local_rots) @ self.key_rest

    def segment_matrices(self, local_rots):
        """(T,n,3,3) armature-space orientations the segment bones must end up with (R_j B_seg_j)."""
        return self.world_rotations(local_rots) @ self.seg_rest

    def pelvis_targets(self, local_rots, trans):
        """(T,3) where the root segment bone's head must be: scale * A @ SMPL pelvis (armature space)."""
        trans = np.asarray(trans, dtype=np.float64)
        if trans.ndim != 2 or trans.shape[1] != 3 or len(trans) != len(local_rots):
            raise InputError(f"translation must be ({len(local_rots)},3), got {trans.shape}", field="trans")
        _, pos = forward_kinematics(np.asarray(local_rots, dtype=np.float64), trans)
        return self.scale * pos[:, 0] @ self.frame.T

    def root_heads(self, local_rots, trans):
        """(T,3) armature-space head of the root key bone so that the root segment's head sits at
        scale * A @ (SMPL pelvis world position), given the root's rotation."""
        pelvis = self.pelvis_targets(local_rots, trans)
        r0 = self.world_rotations(local_rots)[:, self.root_index]
        return pelvis - r0 @ (self.root_seg_head - self.root_key_head)

    def solve(self, local_rots, trans=None):
        """Analytic solve (rigs without constraints between key bones).

        Returns ({key bone: (T,4) wxyz basis quaternions}, root location (T,3) in the root key bone's
        rest frame or None). Assumes the root key bone's own parents stay at rest, and that the root
        key bone takes the translation (else use the evaluated solve).
        """
        if self.root_bone != self.key_names[self.root_index]:
            raise InputError(f"the analytic solve keys the translation on {self.key_names[self.root_index]!r}, "
                             f"the map asks for {self.root_bone!r}: use the evaluated solve", field="method")
        r = self.world_rotations(local_rots)
        anc = self.ancestors
        r_anc = np.where((anc >= 0)[None, :, None, None], r[:, np.maximum(anc, 0)], np.eye(3))
        b = self.key_rest
        basis = np.swapaxes(b, -1, -2) @ np.swapaxes(r_anc, -1, -2) @ r @ b
        quats = make_continuous(matrix_to_quat(basis))
        out = {n: quats[:, i] for i, n in enumerate(self.key_names)}
        loc = None
        if trans is not None:
            heads = self.root_heads(local_rots, trans)
            loc = (heads - self.root_key_head) @ self.key_rest[self.root_index]  # B^T (h' - h)
        return out, loc


def segment_directions(local_rots, frame=np.eye(3), joints=LIMB_SEGMENTS):
    """(T,k,3) unit directions of SMPL segments (joint -> main child) from FK, mapped by frame."""
    _, pos = forward_kinematics(np.asarray(local_rots, dtype=np.float64))
    js = list(joints)
    kids = [smpl_segment_child(j) for j in js]
    d = pos[:, kids] - pos[:, js]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d @ np.asarray(frame).T

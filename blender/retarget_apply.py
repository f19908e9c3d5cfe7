"""Retarget SMPL motion onto the animator's own rig (Mixamo, Rigify, SMPL-X add-on, any armature):
the Blender half (operators/retarget_rig.py registers the operators that call it).

The math is gaip_blender.retarget_rig (numpy, core-tested). This module reads the target's rest
matrices, picks or edits the bone map, solves, and writes one Action with keyframing.write_pose_action
(the target's own bones are keyed; nothing else of the rig is changed, except that a Rigify rig's
limbs are switched to FK, which the keys need).

Two solves:
- analytic (rigs without constraints on or above the key bones: Mixamo, SMPL-X, plain rigs): exact
  and fast, straight from the rest matrices.
- evaluated (rigs with constraints in the chains, e.g. Rigify): per frame, each key bone's
  armature-space matrix is set level by level (parents first, the depsgraph updated in between)
  and the resulting basis rotations are read back. Slower (~ levels x depsgraph updates per frame).
"""
import bpy
import numpy as np
from mathutils import Matrix

from ..gaip_blender import retarget_rig as rr
from ..gaip_blender.errors import InputError
from ..gaip_blender.fk import global_to_local
from ..gaip_blender.skeleton import JOINT_NAMES, REST_OFFSETS, detect_scheme
from .armature import ArmatureMap
from .keyframing import write_pose_action


JOINT_LABELS = tuple(n.replace("_", " ").capitalize() for n in JOINT_NAMES)


# --- reading the target ------------------------------------------------------------------------------

def read_rest(obj):
    """({bone: (4,4) matrix_local}, {bone: parent name or None}) of an armature object."""
    bones = obj.data.bones
    rest = {b.name: np.array(b.matrix_local) for b in bones}
    parents = {b.name: (b.parent.name if b.parent else None) for b in bones}
    return rest, parents


def stored_map(obj):
    """The bone map edited on the object (Object.gaip_bone_map), as a BoneMap, or None if empty."""
    items = getattr(obj, "gaip_bone_map", None)
    if not items:
        return None
    key = {JOINT_NAMES.index(it.joint): it.bone for it in items if it.bone}
    return rr.BoneMap(key, preset="generic") if key else None


def bone_map_for(obj, preset="auto"):
    """The BoneMap to use for obj: a preset's, the edited map (preset 'generic'), or name matching."""
    if obj is None or obj.type != 'ARMATURE':
        raise InputError("the target must be an armature", field="target")
    names = [b.name for b in obj.data.bones]
    if preset == "generic":
        found = stored_map(obj)
        if found is None:
            _, parents = read_rest(obj)
            found = rr.BoneMap(rr.match_bone_names(names, parents))
        return found
    if preset == "auto":
        found_preset, found = rr.detect_preset(names)
        if found is None:
            return bone_map_for(obj, "generic")
        return found
    found = rr.preset_map(preset, names)
    if found is None:
        raise InputError(f"armature {obj.name!r} does not have the bones of the {preset} preset",
                         field="preset")
    return found


def fill_stored_map(obj, bone_map):
    """Write a BoneMap into obj.gaip_bone_map (one row per SMPL joint; unmapped rows empty)."""
    items = obj.gaip_bone_map
    items.clear()
    for j, name in enumerate(JOINT_NAMES):
        it = items.add()
        it.joint = name
        it.bone = bone_map.key.get(j, "")


def _has_constraints_in_chains(obj, bone_map):
    names = set(bone_map.key.values())
    for name in names:
        pb = obj.pose.bones[name]
        while pb is not None:
            if any(c.enabled and c.influence > 0 for c in pb.constraints) and pb.name not in names:
                return True
            pb = pb.parent
    return False


def apply_settings(obj, bone_map):
    """Set the rig's switches a preset needs (Rigify: limbs in FK). Returns [(bone, prop, old)]."""
    changed = []
    for bone, prop, value in bone_map.settings:
        pb = obj.pose.bones.get(bone)
        if pb is not None and prop in pb.keys() and pb[prop] != value:
            changed.append((bone, prop, pb[prop]))
            pb[prop] = value
    return changed


# --- reading an SMPL source ----------------------------------------------------------------------------

def smpl_motion_from_armature(obj, frame_start, frame_end):
    """SMPL local rotations (T,24,3,3) and translation (T,3) of an SMPL armature's animation.

    Evaluates the scene at each frame (whatever drives the armature: an Action, NLA, constraints).
    """
    amap = ArmatureMap(obj)
    scene = bpy.context.scene
    frames = list(range(int(frame_start), int(frame_end) + 1))
    if not frames:
        raise InputError(f"empty frame range {frame_start}..{frame_end}", field="frames")
    keep = scene.frame_current
    glob = np.empty((len(frames), 24, 3, 3))
    heads = np.empty((len(frames), 3))
    try:
        for t, f in enumerate(frames):
            scene.frame_set(f)
            for j, name in enumerate(amap.names):
                glob[t, j] = np.array(obj.pose.bones[name].matrix)[:3, :3]
            heads[t] = np.array(obj.pose.bones[amap.root].matrix)[:3, 3]
    finally:
        scene.frame_set(keep)
    a = amap.frame
    glob = a.T @ (glob @ np.swapaxes(amap.rest_rots, -1, -2)) @ a  # G = A^T (W B^T) A
    trans = heads @ a / amap.scale - REST_OFFSETS[0]
    return global_to_local(glob), trans


# --- solving and keying ----------------------------------------------------------------------------------

def _rotation_gap_deg(a, b):
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _evaluated_solve(obj, plan, local_rots, trans, passes=4, tol_deg=0.01):
    """Closed-loop solve through Blender's evaluation (constraints, reversed chains included).

    Per frame, level by level (SMPL depth), each key bone's armature-space matrix is set to its
    wanted orientation W_j (Blender converts it to a basis through the parents as evaluated, with
    their constraints); the depsgraph is updated after each level. The root bone is moved until the
    root segment's head is where the pelvis must be. Passes repeat until nothing moves by more than
    tol_deg (or 0.01 cm): one pass is exact on a plain rig; Rigify's hip chain, which hangs
    downwards from the torso pivot (spine_fk below spine_fk.001), needs a second.
    """
    want = plan.key_matrices(local_rots)
    pelvis = plan.pelvis_targets(local_rots, trans) if trans is not None else None
    levels = {}
    for i, j in enumerate(plan.joints):
        levels.setdefault(rr._depth(j), []).append(i)
    order = [levels[d] for d in sorted(levels)]
    keys = [obj.pose.bones[n] for n in plan.key_names]
    root = obj.pose.bones[plan.root_bone]
    root_seg = obj.pose.bones[plan.seg_names[plan.root_index]]
    for pb in keys + [root]:
        pb.rotation_mode = 'QUATERNION'
    touched = list(dict.fromkeys(keys + [root]))
    keep = [(tuple(pb.location), tuple(pb.rotation_quaternion), tuple(pb.scale)) for pb in touched]
    n = len(local_rots)
    quats = np.empty((n, len(keys), 4))
    root_loc = np.empty((n, 3)) if pelvis is not None else None
    view_layer = bpy.context.view_layer
    worst = 0.0
    try:
        for t in range(n):
            for _ in range(passes):
                moved = 0.0
                if pelvis is not None:
                    gap = pelvis[t] - np.array(root_seg.matrix.translation)
                    m = root.matrix.copy()
                    m.translation = np.array(m.translation) + gap
                    root.matrix = m
                    view_layer.update()
                    moved = max(moved, float(np.linalg.norm(gap)) * 100)  # cm, on the same scale as deg
                for level in order:
                    for i in level:
                        key = keys[i].matrix
                        moved = max(moved, _rotation_gap_deg(np.array(key)[:3, :3], want[t, i]))
                        m = Matrix(want[t, i].tolist()).to_4x4()
                        m.translation = key.translation
                        keys[i].matrix = m
                        if keys[i] != root:
                            keys[i].location = (0.0, 0.0, 0.0)
                        keys[i].scale = (1.0, 1.0, 1.0)
                    view_layer.update()
                if moved < tol_deg:
                    break
            worst = max(worst, moved)
            quats[t] = [tuple(pb.rotation_quaternion) for pb in keys]
            if root_loc is not None:
                root_loc[t] = tuple(root.location)
    finally:
        for pb, (loc, rot, scale) in zip(touched, keep):
            pb.location, pb.rotation_quaternion, pb.scale = loc, rot, scale
    quats = rr.make_continuous(quats)
    return {name: quats[:, i] for i, name in enumerate(plan.key_names)}, root_loc, worst


def retarget_onto(target, local_rots, trans=None, bone_map=None, action_name=None, frame_start=1,
                  method="auto", replace=True):
    """Key the target armature's own bones with an SMPL motion. Returns (Action, info dict).

    local_rots (T,24,3,3) SMPL local rotations, trans (T,3) or None. bone_map: a BoneMap (default:
    preset detection / name matching). method: 'auto' | 'analytic' | 'evaluated'.
    """
    local_rots = np.asarray(local_rots, dtype=np.float64)
    if bone_map is None:
        bone_map = bone_map_for(target, "auto")
    rest, parents = read_rest(target)
    plan = rr.RetargetPlan(bone_map, rest, parents)
    changed = apply_settings(target, bone_map)
    if method == "auto":
        simple = plan.root_bone == plan.key_names[plan.root_index] and \
            all(bone_map.segment[j] == bone_map.key[j] for j in plan.joints)
        method = "evaluated" if not simple or _has_constraints_in_chains(target, bone_map) else "analytic"
    anim = target.animation_data
    previous = anim.action if anim is not None else None
    if method == "evaluated":
        if anim is not None:
            anim.action = None  # the old keys would overwrite the pose while solving
        try:
            quats, loc, residual = _evaluated_solve(target, plan, local_rots, trans)
        finally:
            if anim is not None and previous is not None:
                anim.action = previous
    elif method == "analytic":
        quats, loc = plan.solve(local_rots, trans)
        residual = 0.0
    else:
        raise InputError(f"unknown solve method {method!r}", field="method")
    frames = frame_start + np.arange(len(local_rots), dtype=np.float64)
    action = write_pose_action(target, action_name or f"{target.name}_retarget", quats, frames,
                               root_locations=loc, root_bone=plan.root_bone if loc is not None else None,
                               replace=replace)
    info = {"preset": bone_map.preset, "method": method, "bones": len(quats), "frames": len(frames),
            "scale": plan.scale, "settings_changed": changed, "last_correction": residual}
    return action, info

"""Fast, safe writing of pose-bone animation into an Action (Blender 4.2 .. 5.x).

The one entry point other code should use is `write_pose_action`. It writes every key of every
curve in bulk (`keyframe_points.add(n)` + `foreach_set("co", ...)`), which is ~300x faster than
`pose_bone.keyframe_insert` for mocap-sized data, and it knows both Action APIs:

- Blender 4.4+ (required in 5.0, where Action.fcurves is gone): slotted actions. A slot is added
  for the object, the F-curves go into that slot's channelbag (5.0:
  `bpy_extras.anim_utils.action_ensure_channelbag_for_slot`; 4.4/4.5 lack that helper, so the
  layer, keyframe strip and `strip.channelbag(slot, ensure=True)` are made here), and
  `animation_data.action_slot` is set. (4.4/4.5 still accept the legacy `action.fcurves`, but that
  makes a "Legacy Slot" that assigning the Action does not bind: the bones would not move.)
- Blender 4.2 / 4.3: the legacy `action.fcurves.new(data_path, index=, action_group=)`.

Replacing is atomic: the new keys are written into a fresh Action first; only when that succeeded is
an existing Action of the same name remapped to the new one (every user: objects, NLA strips)
and removed, and the new one takes its name. If anything fails half-way the fresh Action is
deleted and the object and the old Action are untouched.
"""
import bpy
import numpy as np

from ..gaip_blender.errors import InputError

QUAT_PATH = 'pose.bones["{}"].rotation_quaternion'
LOC_PATH = 'pose.bones["{}"].location'


def _is_slotted(action):
    return hasattr(action, "slots") and hasattr(action, "layers")


def _ensure_channelbag(action, slot):
    from bpy_extras import anim_utils
    if hasattr(anim_utils, "action_ensure_channelbag_for_slot"):  # 5.0
        return anim_utils.action_ensure_channelbag_for_slot(action, slot)
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type='KEYFRAME')
    return strip.channelbag(slot, ensure=True)


class _CurveWriter:
    """Creates F-curves on an action with whichever API this Blender has."""

    def __init__(self, action, obj):
        self.action = action
        self.slot = None
        if _is_slotted(action):
            self.slot = action.slots.new(id_type='OBJECT', name=obj.name)
            self._bag = _ensure_channelbag(action, self.slot)
            self._groups = {}
            self._new = self._new_in_bag
        else:
            action.id_root = 'OBJECT'
            self._new = lambda path, i, group: action.fcurves.new(path, index=i, action_group=group)

    def _new_in_bag(self, path, index, group):
        try:
            return self._bag.fcurves.new(path, index=index, group_name=group)
        except TypeError:  # 4.4/4.5: no group_name; the group is made and set here
            fc = self._bag.fcurves.new(path, index=index)
            if group not in self._groups:
                self._groups[group] = self._bag.groups.new(group)
            fc.group = self._groups[group]
            return fc

    def curve(self, data_path, index, group, frames, values, interpolation):
        fc = self._new(data_path, index, group)
        n = len(frames)
        fc.keyframe_points.add(n)
        co = np.empty(2 * n, dtype=np.float32)
        co[0::2], co[1::2] = frames, values
        fc.keyframe_points.foreach_set("co", co)
        ipo = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items[interpolation].value
        fc.keyframe_points.foreach_set("interpolation", np.full(n, ipo, dtype=np.int32))
        fc.update()
        return fc


def _check_inputs(obj, bone_quats, frames, root_locations, root_bone):
    if obj is None or obj.type != 'ARMATURE':
        raise InputError("write_pose_action needs an armature object", field="obj")
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 1 or len(frames) == 0:
        raise InputError(f"frames must be a non-empty 1-D array, got shape {frames.shape}", field="frames")
    if not np.all(np.isfinite(frames)) or np.any(np.diff(frames) <= 0):
        raise InputError("frames must be finite and strictly increasing", field="frames")
    quats = {}
    for name, q in bone_quats.items():
        if name not in obj.pose.bones:
            raise InputError(f"armature {obj.name!r} has no bone {name!r}", field="bone_quats")
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (len(frames), 4):
            raise InputError(f"bone {name!r}: quaternions must be ({len(frames)}, 4), got {q.shape}",
                             field="bone_quats")
        bad = np.flatnonzero(~np.all(np.isfinite(q), axis=1) | (np.linalg.norm(q, axis=1) < 1e-8))
        if bad.size:
            raise InputError(f"bone {name!r}: non-finite or zero quaternion", frame=int(bad[0]),
                             field="bone_quats")
        quats[name] = q
    if root_locations is None:
        return frames, quats, None, None
    loc = np.asarray(root_locations, dtype=np.float64)
    if loc.shape != (len(frames), 3):
        raise InputError(f"root_locations must be ({len(frames)}, 3), got {loc.shape}", field="root_locations")
    bad = np.flatnonzero(~np.all(np.isfinite(loc), axis=1))
    if bad.size:
        raise InputError("non-finite root location", frame=int(bad[0]), field="root_locations")
    if root_bone is None:
        roots = [n for n in quats if not _has_ancestor_in(obj.pose.bones[n], quats)]
        if len(roots) != 1:
            raise InputError(f"cannot tell the root bone among {roots}; pass root_bone=", field="root_bone")
        root_bone = roots[0]
    elif root_bone not in obj.pose.bones:
        raise InputError(f"armature {obj.name!r} has no bone {root_bone!r}", field="root_bone")
    return frames, quats, loc, root_bone


def _has_ancestor_in(pose_bone, names):
    p = pose_bone.parent
    while p is not None:
        if p.name in names:
            return True
        p = p.parent
    return False


def write_pose_action(obj, action_name, bone_quats, frames, root_locations=None, root_bone=None,
                      replace=True, interpolation='LINEAR'):
    """Write pose-bone rotations (and optionally the root's location) as an Action on `obj`.

    obj: armature object. action_name: the Action's name.
    bone_quats: {bone name: (T,4) wxyz quaternions}; each bone's rotation_mode is set to QUATERNION.
    frames: (T,) strictly increasing frame numbers (floats allowed).
    root_locations: optional (T,3) pose-bone `location` values of root_bone (default: the one bone
    of bone_quats with no ancestor in bone_quats).
    replace: True replaces an existing Action called action_name (its users are remapped to the
    new one); False keeps it and lets Blender give the new Action a unique name (".001").
    interpolation: key interpolation, e.g. 'LINEAR', 'CONSTANT', 'BEZIER'.
    Returns the new bpy.types.Action, assigned to obj (with its slot on 4.4+). An Action of another
    name that obj had before gets a fake user rather than being orphaned. Raises InputError on bad
    input before anything is changed.
    """
    frames, quats, loc, root_bone = _check_inputs(obj, bone_quats, frames, root_locations, root_bone)
    old = bpy.data.actions.get(action_name) if replace else None
    action = bpy.data.actions.new(action_name + ".gaip_tmp" if old else action_name)
    try:
        writer = _CurveWriter(action, obj)
        for name, q in quats.items():
            for i in range(4):
                writer.curve(QUAT_PATH.format(name), i, name, frames, q[:, i], interpolation)
        if loc is not None:
            for i in range(3):
                writer.curve(LOC_PATH.format(root_bone), i, root_bone, frames, loc[:, i], interpolation)
    except BaseException:  # a cancel (KeyboardInterrupt) too: never leave the half-written Action behind
        bpy.data.actions.remove(action)
        raise
    if old is not None:
        action.use_fake_user = old.use_fake_user
        old.user_remap(action)
        bpy.data.actions.remove(old)
        action.name = action_name
    for name in quats:
        obj.pose.bones[name].rotation_mode = 'QUATERNION'
    anim = obj.animation_data or obj.animation_data_create()
    previous = anim.action
    if previous is not None and previous != action and previous.users <= 1:
        previous.use_fake_user = True  # it would otherwise be purged on save: keep the user's data
    anim.action = action
    if writer.slot is not None:
        anim.action_slot = writer.slot
    return action


def action_bone_quats(action, bone_names, frames, obj=None):
    """Read back (T,4) quaternions per bone by evaluating the action's F-curves (for checks/tools)."""
    if _is_slotted(action):
        from bpy_extras import anim_utils
        slot = obj.animation_data.action_slot if obj is not None else action.slots[0]
        bag = anim_utils.action_get_channelbag_for_slot(action, slot)  # None for a None slot
        if bag is None:
            raise InputError(f"action {action.name!r} has no curves for the object's slot", field="action_slot")
        curves = bag.fcurves
    else:
        curves = action.fcurves
    out = {}
    for name in bone_names:
        cols = []
        for i in range(4):
            fc = curves.find(QUAT_PATH.format(name), index=i)
            if fc is None:
                raise InputError(f"action {action.name!r} has no curve for bone {name!r}", field=f"[{i}]")
            cols.append([fc.evaluate(f) for f in frames])
        out[name] = np.array(cols).T
    return out

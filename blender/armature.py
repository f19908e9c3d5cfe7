"""SMPL armatures in Blender: build one, recognise one, and pose or animate one from SMPL rotations.

The math lives in gaip_blender.blender_space (numpy, core-tested); this module only reads bone rest
matrices out of Blender and writes pose bones / actions back.
"""
import bpy
import numpy as np

from ..gaip_blender import blender_space
from ..gaip_blender.errors import InputError
from ..gaip_blender.skeleton import NUM_JOINTS, PARENTS, detect_scheme, scheme_names
from .keyframing import write_pose_action

SCHEME_ITEMS = (
    ('smpl', "SMPL (Pelvis, L_Hip, …)", "Plain SMPL bone names"),
    ('smplx', "SMPL-X style (pelvis, left_hip, …)", "Meshcapade / MPI SMPL-X add-on names"),
    ('fbx', "SMPL FBX (m_avg_Pelvis, …)", "Names of the old SMPL FBX files"),
)


def select_only(context, obj):
    """Deselect everything else; obj selected and active (after adding or baking onto it)."""
    for other in context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


def build_smpl_armature(collection, name="SMPL", scheme="smpl", location=(0.0, 0.0, 0.0), joints=None):
    """Create a 24-bone armature object at SMPL's neutral rest joints (z-up), linked to collection.

    joints: (24,3) other rest joints in the SMPL frame (a shaped SMPL body's); they are stored on the
    object ("gaip_smpl_joints") so ArmatureMap measures the armature against them, not the neutral body.

    Bones are parented like SMPL, unconnected (so heads sit exactly on the joints), in quaternion
    rotation mode. Returns the object. Works headless: edit bones are made through a temporary
    context override of the view layer's active object.
    """
    if scheme not in ("smpl", "smplx", "fbx", "fbx_female"):
        raise InputError(f"unknown naming scheme {scheme!r}", field="scheme")
    names = scheme_names(scheme)
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    collection.objects.link(obj)
    heads, tails = blender_space.rest_bone_layout(joints)
    view_layer = bpy.context.view_layer
    previous_active = view_layer.objects.active
    view_layer.objects.active = obj
    with bpy.context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
        bpy.ops.object.mode_set(mode='EDIT')
        try:
            bones = []
            for j, bone_name in enumerate(names):
                eb = data.edit_bones.new(bone_name)
                eb.head, eb.tail, eb.roll = heads[j], tails[j], 0.0
                bones.append(eb)
            for j, p in enumerate(PARENTS):
                if p >= 0:
                    bones[j].parent = bones[p]
                    bones[j].use_connect = False
        finally:
            bpy.ops.object.mode_set(mode='OBJECT')
    if previous_active is not None:
        view_layer.objects.active = previous_active
    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    obj["gaip_scheme"] = scheme
    if joints is not None:
        obj["gaip_smpl_joints"] = np.asarray(joints, dtype=np.float64).ravel().tolist()
    return obj


class ArmatureMap:
    """How one armature's bones stand relative to SMPL: names, rest rotations, frame and scale."""

    def __init__(self, obj):
        if obj is None or obj.type != 'ARMATURE':
            raise InputError("not an armature object", field="object")
        bones = obj.data.bones
        self.scheme = detect_scheme(b.name for b in bones)
        if self.scheme is None:
            raise InputError(f"armature {obj.name!r} has no complete set of SMPL bone names "
                             "(SMPL, SMPL-X style or SMPL FBX)", field="bones")
        self.names = scheme_names(self.scheme)
        mats = np.array([np.array(bones[n].matrix_local) for n in self.names])
        self.rest_rots = mats[:, :3, :3]
        ref = obj.get("gaip_smpl_joints")  # built at a shaped body's joints: measure against those
        ref = np.array(list(ref), dtype=np.float64).reshape(NUM_JOINTS, 3) if ref is not None else None
        self.frame, self.scale = blender_space.frame_from_rest(mats[:, :3, 3], joints_smpl=ref)
        parents = {b.name: (b.parent.name if b.parent else None) for b in bones}
        self.ancestors = blender_space.driven_ancestors(parents, self.names)

    @property
    def root(self):
        return self.names[0]

    def convert(self, local_rots, trans=None):
        """(T,24,3,3) SMPL local rotations (+ (T,3) translation) -> ({bone: (T,4)}, (T,3) or None)."""
        quats = blender_space.pose_bone_quaternions(local_rots, self.rest_rots, self.frame, self.ancestors)
        bone_quats = {n: quats[:, j] for j, n in enumerate(self.names)}
        loc = None
        if trans is not None:
            loc = blender_space.root_bone_locations(trans, self.rest_rots[0], self.frame, self.scale)
        return bone_quats, loc


def _as_sequence(local_rots, trans):
    local_rots = np.asarray(local_rots, dtype=np.float64)
    if local_rots.shape[-3:] != (NUM_JOINTS, 3, 3):
        raise InputError(f"SMPL rotations must be (T,24,3,3), got {local_rots.shape}", field="local_rots")
    single = local_rots.ndim == 3
    local_rots = local_rots.reshape(-1, NUM_JOINTS, 3, 3)
    if trans is not None:
        trans = np.asarray(trans, dtype=np.float64).reshape(-1, 3)
        if len(trans) != len(local_rots):
            raise InputError(f"{len(trans)} translations for {len(local_rots)} poses", field="trans")
    return local_rots, trans, single


def apply_smpl_pose(obj, local_rots, trans=None):
    """Set obj's pose bones to one SMPL pose: local_rots (24,3,3), trans (3,) or None."""
    local_rots, trans, _ = _as_sequence(local_rots, trans)
    amap = ArmatureMap(obj)
    bone_quats, loc = amap.convert(local_rots[:1], None if trans is None else trans[:1])
    for name, q in bone_quats.items():
        pb = obj.pose.bones[name]
        pb.rotation_mode = 'QUATERNION'
        pb.rotation_quaternion = q[0]
    if loc is not None:
        obj.pose.bones[amap.root].location = loc[0]


def write_smpl_action(obj, action_name, local_rots, trans=None, frame_start=1, replace=True):
    """Animate obj with an SMPL motion, one key per frame from frame_start. Returns the Action."""
    local_rots, trans, _ = _as_sequence(local_rots, trans)
    amap = ArmatureMap(obj)
    bone_quats, loc = amap.convert(local_rots, trans)
    frames = frame_start + np.arange(len(local_rots), dtype=np.float64)
    return write_pose_action(obj, action_name, bone_quats, frames, root_locations=loc,
                             root_bone=amap.root, replace=replace)

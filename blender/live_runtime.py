"""The one live session of this Blender process and what the main thread keeps about it.

Blender data (scene properties) holds the user's settings and the take list; the running
LiveSession (threads, ports) cannot live in Blender data, so it lives here. Everything in this module
runs on the main thread.
"""
import bpy
import numpy as np

from ..gaip_blender import blender_space
from ..gaip_blender.rotations import matrix_to_quat
from ..gaip_blender.skeleton import PARENTS
from .armature import ArmatureMap


class BoneConverter:
    """SMPL pose (24,3,3) -> rotation_quaternion of the SMPL bones (24,4), numpy only: safe to run in
    the session's engine thread. `index` places them in obj.pose.bones order.

    Same result as blender_space.pose_bone_quaternions. When every bone's nearest driven ancestor is
    its SMPL parent (any armature built by this project, most SMPL rigs), that function's
    B^T (F G_parent F^T)^T (F G F^T) B reduces to B^T F L F^T B with the local rotation L (F is a
    rotation), so no forward kinematics is needed: two batched 3x3 products per pose.
    """

    def __init__(self, obj, amap):
        self.key = (obj.name, obj.data.name)
        self.rest_rots, self.frame, self.ancestors = amap.rest_rots, amap.frame, amap.ancestors
        self.root, self.scale = amap.root, amap.scale
        order = {pb.name: i for i, pb in enumerate(obj.pose.bones)}
        self.index = np.array([order[n] for n in amap.names])
        self.n_bones = len(order)
        self.direct = bool(np.array_equal(np.asarray(amap.ancestors), np.asarray(PARENTS)))
        f = np.asarray(amap.frame, dtype=np.float64)
        b = np.asarray(amap.rest_rots, dtype=np.float64)
        self._left = np.swapaxes(b, -1, -2) @ f          # B^T F
        self._right = f.T @ b                           # F^T B

    def __call__(self, pose):
        pose = np.asarray(pose, dtype=np.float64)
        if self.direct:
            return matrix_to_quat(self._left @ pose @ self._right)
        return blender_space.pose_bone_quaternions(pose[None], self.rest_rots, self.frame, self.ancestors)[0]

    def root_location(self, trans):
        """SMPL root translation (3,) -> the root pose bone's location (3,) (as a bake keys it)."""
        return blender_space.root_bone_locations(np.asarray(trans, dtype=np.float64)[None], self.rest_rots[0],
                                                 self.frame, self.scale)[0]


class Runtime:
    def __init__(self):
        self.session = None          # gaip_blender.live.session.LiveSession
        self.target = ""             # name of the armature object the live pose goes to
        self.last_pose = None        # the LivePose last applied
        self.applied = 0             # poses applied since connect
        self.message = ""            # last wizard / error message for the panel
        self.take_error = ""         # why the last take stopped early (disk full...), until the next Record
        self.simulator = None        # an in-process Simulator started from the panel, if any
        self._amap = None
        self._amap_key = None
        self.converter = None        # BoneConverter of the current target
        self._conv_map = None
        self._last_redraw = 0.0

    def reset(self):
        self.__init__()

    def target_object(self):
        obj = bpy.data.objects.get(self.target) if self.target else None
        return obj if obj is not None and obj.type == 'ARMATURE' else None

    def armature_map(self, obj):
        """ArmatureMap of obj, cached until the armature (or its rest pose) changes."""
        key = (obj.name, obj.data.name, len(obj.data.bones), obj.data.bones[0].matrix_local.copy().freeze()
               if len(obj.data.bones) else None)
        if self._amap is None or self._amap_key != key:
            self._amap = ArmatureMap(obj)
            self._amap_key = key
        return self._amap

    def bone_converter(self, obj):
        """The BoneConverter for obj (rebuilt when the armature changes); also handed to the session
        so the engine thread converts each pose before the tick needs it."""
        amap = self.armature_map(obj)
        if self.converter is None or self.converter.key != (obj.name, obj.data.name) or self._conv_map is not amap:
            self.converter = BoneConverter(obj, amap)
            self._conv_map = amap
            for name in amap.names:
                obj.pose.bones[name].rotation_mode = 'QUATERNION'
            if self.session is not None:
                self.session.pose_converter = self.converter
        return self.converter

    def apply_pose(self, obj, pose, converted=None, trans=None, translation="on"):
        """Set obj's pose bones to one SMPL pose (24,3,3); `converted` = LivePose.converted, used when
        it was made by the current converter (no conversion on the main thread then). translation
        (root_motion.KEY_MODES): "on" moves the root to `trans` (held at rest while trans is None),
        "inplace" holds it at rest, "off" leaves its location alone."""
        conv = self.bone_converter(obj)
        quats = converted[1] if converted is not None and converted[0] is conv else conv(pose)
        bones = obj.pose.bones
        if len(bones) != conv.n_bones:
            self.converter = None
            conv = self.bone_converter(obj)
            quats = conv(pose)
        buf = np.empty((conv.n_bones, 4), np.float32)
        bones.foreach_get("rotation_quaternion", buf.reshape(-1))
        buf[conv.index] = quats
        bones.foreach_set("rotation_quaternion", buf.reshape(-1))
        if translation != "off":
            root = bones[conv.root]
            root.location = conv.root_location(trans) if translation == "on" and trans is not None else (0.0, 0.0, 0.0)
        obj.update_tag()


RUNTIME = Runtime()


def get():
    return RUNTIME

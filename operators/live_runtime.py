"""The one live session of this Blender process and what the main thread keeps about it.

Blender data (scene properties) holds the user's settings and the take list; the running
LiveSession (threads, ports) cannot live in Blender data, so it lives here. Everything in this module
runs on the main thread.
"""
import bpy
import numpy as np

from .armature import ArmatureMap


class Runtime:
    def __init__(self):
        self.session = None          # gaip_blender.live.session.LiveSession
        self.target = ""             # name of the armature object the live pose goes to
        self.last_pose = None        # the LivePose last applied
        self.applied = 0             # poses applied since connect
        self.message = ""            # last wizard / error message for the panel
        self.simulator = None        # an in-process Simulator started from the panel, if any
        self._amap = None
        self._amap_key = None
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

    def apply_pose(self, obj, pose):
        """Set obj's pose bones to one SMPL pose (24,3,3) through the cached map."""
        amap = self.armature_map(obj)
        quats, _ = amap.convert(np.asarray(pose, dtype=np.float64)[None])
        bones = obj.pose.bones
        for name, q in quats.items():
            pb = bones[name]
            if pb.rotation_mode != 'QUATERNION':
                pb.rotation_mode = 'QUATERNION'
            pb.rotation_quaternion = q[0]


RUNTIME = Runtime()


def get():
    return RUNTIME

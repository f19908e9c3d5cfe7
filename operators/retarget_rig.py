"""Operators and properties of "Retarget to rig": the editable bone map and the retarget operator (the
work is blender/retarget_apply.py, the math gaip_blender/retarget_rig.py)."""
import bpy

from ..blender.retarget_apply import (bone_map_for, fill_stored_map, read_rest, retarget_onto,
                                      smpl_motion_from_armature)
from ..gaip_blender import retarget_rig as rr
from ..gaip_blender.errors import InputError
from ..gaip_blender.skeleton import detect_scheme


# --- bpy types: the editable bone map and the operators ---------------------------------------------------

class GAIP_PG_bone_map_item(bpy.types.PropertyGroup):
    joint: bpy.props.StringProperty(name="SMPL joint", description="The SMPL joint this row maps")
    bone: bpy.props.StringProperty(name="Bone", description="Bone of this armature that the joint drives "
                                   "(empty: not driven)")


def _source_poll(self, obj):
    return obj.type == 'ARMATURE' and detect_scheme(b.name for b in obj.data.bones) is not None


class GAIP_OT_bone_map_auto(bpy.types.Operator):
    """Fill the bone map of the active armature from its preset or by matching bone names"""
    bl_idname = "gaip.bone_map_auto"
    bl_label = "Match bones"
    bl_options = {'REGISTER', 'UNDO'}

    preset: bpy.props.EnumProperty(name="Rig", description="Which kind of rig the target is",
                                   items=rr.PRESET_ITEMS, default='auto')

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == 'ARMATURE'

    def execute(self, context):
        obj = context.active_object
        names = [b.name for b in obj.data.bones]
        try:
            if self.preset in ("auto", "generic"):
                preset, bmap = rr.detect_preset(names)
                if bmap is None or self.preset == "generic":
                    bmap = rr.BoneMap(rr.match_bone_names(names, read_rest(obj)[1]))
            else:
                bmap = bone_map_for(obj, self.preset)
        except InputError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        fill_stored_map(obj, bmap)
        self.report({'INFO'}, f"Matched {len(bmap.key)} of 24 joints")
        return {'FINISHED'}


class GAIP_OT_retarget_to_rig(bpy.types.Operator):
    """Key the active armature's own bones with the motion of an SMPL armature"""
    bl_idname = "gaip.retarget_to_rig"
    bl_label = "Retarget to rig"
    bl_options = {'REGISTER', 'UNDO'}

    preset: bpy.props.EnumProperty(name="Rig", description="Which kind of rig the target is; "
                                   "Bone map uses the map edited below", items=rr.PRESET_ITEMS, default='auto')
    source: bpy.props.StringProperty(name="Source", description="SMPL armature whose motion is "
                                     "retargeted (empty: the other selected armature)")
    action_name: bpy.props.StringProperty(name="Action", description="Name of the new Action "
                                          "(empty: <rig>_retarget)")

    @classmethod
    def poll(cls, context):
        return context.mode == 'OBJECT' and context.active_object is not None \
            and context.active_object.type == 'ARMATURE'

    def _source(self, context, target):
        if self.source:
            return bpy.data.objects.get(self.source)
        picked = getattr(context.scene, "gaip_retarget_source", None)
        if picked is not None and picked != target:
            return picked
        others = [o for o in context.selected_objects if o.type == 'ARMATURE' and o != target]
        return others[0] if len(others) == 1 else None

    def execute(self, context):
        target = context.active_object
        source = self._source(context, target)
        if source is None:
            self.report({'ERROR'}, "Pick the SMPL armature to take the motion from")
            return {'CANCELLED'}
        anim = source.animation_data
        if anim is None or anim.action is None:
            self.report({'ERROR'}, f"{source.name!r} has no animation to retarget")
            return {'CANCELLED'}
        start, end = (int(round(v)) for v in anim.action.frame_range)
        try:
            local, trans = smpl_motion_from_armature(source, start, end)
            bmap = bone_map_for(target, self.preset)
            action, info = retarget_onto(target, local, trans, bmap, self.action_name or None, frame_start=start)
        except InputError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        msg = f"Retargeted {info['frames']} frames onto {info['bones']} bones of {target.name!r}"
        if info["settings_changed"]:
            msg += " (limbs switched to FK)"
        self.report({'INFO'}, msg)
        return {'FINISHED'}


CLASSES = (GAIP_PG_bone_map_item, GAIP_OT_bone_map_auto, GAIP_OT_retarget_to_rig)
# (type name, attribute, property factory): assigned after CLASSES are registered, removed before.
PROPERTIES = (
    ("Object", "gaip_bone_map", lambda: bpy.props.CollectionProperty(
        type=GAIP_PG_bone_map_item, name="Bone map", description="SMPL joint -> bone of this armature")),
    ("Object", "gaip_bone_map_index", lambda: bpy.props.IntProperty(
        name="Active row", description="Row of the bone map being edited", default=0)),
    ("Scene", "gaip_retarget_source", lambda: bpy.props.PointerProperty(
        type=bpy.types.Object, name="SMPL source", description="SMPL armature whose motion is "
        "retargeted onto the active rig", poll=_source_poll)),
)

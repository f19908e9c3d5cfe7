"""Operator "Export take" (gaip.take_export): the selected take of the Takes list to BVH or FBX.

The take's Action is played by the armature that uses it (else the live target or the active
armature) and written with Blender's own exporters (blender.export_take). The file browser starts
at <takes folder>/<take>.bvh|.fbx.
"""
from pathlib import Path

import bpy

from ..gaip_blender.errors import GaipError
from ..blender.export_take import export_take

FORMAT_ITEMS = (
    ('BVH', "BVH", "Biovision hierarchy: the armature's motion only"),
    ('FBX', "FBX", "Autodesk FBX: the armature, its body mesh and the take's animation"),
)


def take_armature(context, action):
    """The armature to export the action with: one that plays it, else the live/active armature."""
    users = [o for o in bpy.data.objects if o.type == 'ARMATURE' and o.animation_data is not None
             and o.animation_data.action == action]
    if users:
        return users[0]
    from ..blender.live_takes import target_armature
    return target_armature(context)


class GAIP_OT_take_export(bpy.types.Operator):
    """Export the selected take (its Action on its armature) to a BVH or FBX file"""
    bl_idname = "gaip.take_export"
    bl_label = "Export take"

    index: bpy.props.IntProperty(name="Take", default=-1, description="Take list index (-1: the selected one)")
    format: bpy.props.EnumProperty(name="Format", items=FORMAT_ITEMS, default='BVH',
                                   description="File format to export to")
    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH', default="",
                                       description="File to write (empty: <take>.bvh or .fbx in the takes folder)")
    filter_glob: bpy.props.StringProperty(default="*.bvh;*.fbx", options={'HIDDEN'})

    def _item(self, context):
        s = context.scene.gaip_live
        i = self.index if self.index >= 0 else s.takes_index
        if not 0 <= i < len(s.takes):
            self.report({'ERROR'}, "no take selected")
            return None
        return s.takes[i]

    def _path(self, context, item):
        suffix = "." + self.format.lower()
        if self.filepath:
            path = Path(bpy.path.abspath(self.filepath))
            return path if path.suffix.lower() == suffix else path.with_name(path.name + suffix)
        folder = Path(item.filepath).parent if item.filepath else Path(bpy.path.abspath("//") or ".")
        return folder / (item.name + suffix)

    def invoke(self, context, event):
        item = self._item(context)
        if item is None:
            return {'CANCELLED'}
        self.filepath = str(self._path(context, item))
        self.filter_glob = "*." + self.format.lower()
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        item = self._item(context)
        if item is None:
            return {'CANCELLED'}
        action = bpy.data.actions.get(item.action) if item.action else None
        if action is None:
            self.report({'ERROR'}, f"{item.name}: no Action yet (re-bake the take first)")
            return {'CANCELLED'}
        obj = take_armature(context, action)
        if obj is None:
            self.report({'ERROR'}, "choose an armature (sidebar GAIP Mocap > Live capture > Armature) to export the take with")
            return {'CANCELLED'}
        try:
            path = export_take(obj, action, self._path(context, item), scene=context.scene)
        except GaipError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Exported {item.name} to {path}")
        return {'FINISHED'}


CLASSES = (GAIP_OT_take_export,)

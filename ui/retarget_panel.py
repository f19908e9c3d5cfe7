"""Sidebar section "Retarget to rig": SMPL source, rig preset, the editable bone map."""
import bpy


class GAIP_UL_bone_map(bpy.types.UIList):
    """One row per SMPL joint: the joint and the bone of the active armature it drives"""
    bl_idname = "GAIP_UL_bone_map"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.label(text=item.joint.replace("_", " ").capitalize())
        obj = data
        if obj.type == 'ARMATURE':
            row.prop_search(item, "bone", obj.data, "bones", text="")
        else:
            row.prop(item, "bone", text="")


class GAIP_PT_retarget(bpy.types.Panel):
    bl_idname = "GAIP_PT_retarget"
    bl_label = "Retarget to rig"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "GAIP"
    bl_parent_id = "GAIP_PT_main"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.prop(context.scene, "gaip_retarget_source", text="Source")
        if obj is None or obj.type != 'ARMATURE':
            layout.label(text="Select the rig to animate", icon='INFO')
            return
        row = layout.row(align=True)
        row.operator_menu_enum("gaip.bone_map_auto", "preset", text="Match bones", icon='BONE_DATA')
        if len(obj.gaip_bone_map):
            layout.template_list("GAIP_UL_bone_map", "", obj, "gaip_bone_map", obj, "gaip_bone_map_index",
                                 rows=6)
        layout.operator_menu_enum("gaip.retarget_to_rig", "preset", text="Retarget to rig",
                                  icon='ARMATURE_DATA')


CLASSES = (GAIP_UL_bone_map, GAIP_PT_retarget)

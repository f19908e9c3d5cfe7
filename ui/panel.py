"""The "GAIP" tab in the 3D View sidebar (N panel)."""
import bpy


class GAIP_PT_main(bpy.types.Panel):
    """Root panel of the GAIP tab; later panels use bl_parent_id = "GAIP_PT_main" or bl_category = "GAIP"."""
    bl_idname = "GAIP_PT_main"
    bl_label = "GAIP Mocap"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "GAIP"

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        col.label(text="Armature")
        col.operator_menu_enum("gaip.add_smpl_armature", "scheme", text="Add SMPL armature",
                               icon='ARMATURE_DATA')
        col.operator("gaip.add_smpl_body", text="Add SMPL body", icon='OUTLINER_OB_ARMATURE')


CLASSES = (GAIP_PT_main,)

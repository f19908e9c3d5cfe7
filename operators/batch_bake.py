"""Batch bake (gaip.batch_bake_folder): every IMU file in a folder to its own Action, optionally
exported to BVH next to it (or into a folder). A failing file is reported and skipped."""
from pathlib import Path

import bpy

from ..gaip_blender.errors import GaipError
from ..blender import baking
from .bake import BakeSettings, run_bake


class GAIP_OT_batch_bake_folder(BakeSettings, bpy.types.Operator):
    """Bake every IMU file (.gtake, .pkl, .mvnx, .csv) in a folder, one Action per file"""
    bl_idname = "gaip.batch_bake_folder"
    bl_label = "Batch bake folder (GAIP)"
    bl_options = {'REGISTER', 'UNDO'}

    directory: bpy.props.StringProperty(name="Folder", subtype='DIR_PATH',
                                         description="Folder whose IMU files are baked")
    recursive: bpy.props.BoolProperty(name="Include subfolders", default=True,
                                       description="Also bake the IMU files in subfolders")
    export_bvh: bpy.props.BoolProperty(name="Export BVH", default=False,
                                       description="Also write each baked take as BVH (Blender's exporter)")
    bvh_directory: bpy.props.StringProperty(name="BVH folder", subtype='DIR_PATH', default="",
                                            description="Where the BVH files go (empty: beside each take)")

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT'

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "recursive")
        self.draw_settings(layout)
        layout.prop(self, "export_bvh")
        if self.export_bvh:
            layout.prop(self, "bvh_directory")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        try:
            paths = baking.imu_files_in(bpy.path.abspath(self.directory), self.recursive)
        except GaipError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        bvh_dir = None
        if self.export_bvh:
            bvh_dir = Path(bpy.path.abspath(self.bvh_directory)) if self.bvh_directory else baking.BESIDE
        return run_bake(self, context, paths, bvh_dir=bvh_dir)


CLASSES = (GAIP_OT_batch_bake_folder,)

"""Batch bake (gaip.batch_bake_folder): every IMU file in a folder to its own Action, optionally
exported to BVH next to it (or into a folder). A failing file is reported and skipped."""
from pathlib import Path

import bpy

from ..gaip_blender.errors import GaipError
from ..gaip_blender.importers import formats
from ..blender import baking, blend_file
from .bake import BakeSettings, run_bake


class GAIP_OT_batch_bake_folder(BakeSettings, bpy.types.Operator):
    bl_description = f"Bake every IMU file ({formats.listing()}) in a folder, one Action per file"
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
    save_blend: bpy.props.BoolProperty(
        name="Save the .blend", default=False,
        description="Save this file when the bake is done, keeping the takes other bakes (another Blender, "
                    "python -m gaip_blender bake) saved into it meanwhile")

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
        if bpy.data.filepath:
            layout.prop(self, "save_blend")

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
        if self.save_blend and bpy.data.filepath:
            try:
                blend_file.check_writable(bpy.data.filepath)
            except GaipError as exc:
                self.report({'ERROR'}, str(exc))
                return {'CANCELLED'}
        done = run_bake(self, context, paths, bvh_dir=bvh_dir)
        if done == {'FINISHED'} and self.save_blend and bpy.data.filepath:
            path = bpy.data.filepath
            try:
                report = blend_file.save_merged(path, blend_file.session_synced(path), context.scene)
            except GaipError as exc:
                self.report({'ERROR'}, str(exc))
                return {'CANCELLED'}
            kept = report.appended["actions"]
            self.report({'INFO'}, f"saved {report.path}" + (f", keeping {len(kept)} take(s) another bake saved "
                                                             f"meanwhile: {', '.join(kept)}" if kept else ""))
        return done


CLASSES = (GAIP_OT_batch_bake_folder,)
# (bpy.app.handlers list, function): appended at register, removed at unregister.
HANDLERS = (("load_post", blend_file.remember_session_file), ("save_post", blend_file.remember_session_file))

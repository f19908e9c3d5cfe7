"""File > Import > "IMU take (GAIP)" (gaip.import_imu_take): bake IMU file(s) to Actions.

The work is baking.bake_files; this operator only gathers the choices, shows progress
(window_manager.progress_*) and reports in the status bar.
"""
import bpy
from bpy_extras.io_utils import ImportHelper

from ..gaip_blender.errors import GaipError
from ..gaip_blender.importers import formats
from ..gaip_blender.output_smoothing import DEFAULT_SIGMA
from ..gaip_blender.sensor_anchor import DEFAULT_STRENGTH
from ..blender import baking
from ..blender.armature import SCHEME_ITEMS, select_only

MODE_ITEMS = (
    ('OFFLINE', "Offline (bidirectional, best quality)",
     "Whole take through the bidirectional network: past and future frames inform every pose"),
    ('ONLINE', "Online (live-equivalent)",
     "Exactly what the live path would give: 20 past and 5 future frames per pose"),
)
NEW_ITEM = ('__NEW__', "New SMPL armature", "Create a 24-bone SMPL armature for the take(s)")
# Root translation keys (gaip_blender.root_motion.KEY_MODES, docs/baking.md "Root translation").
TRANSLATION_ITEMS = (
    ('ON', "Moves through the scene", "Key the root's location from the estimated translation "
     "(a model without a translation model bakes in place and says so)"),
    ('INPLACE', "In place", "Key the root's location at its rest position on every frame"),
    ('OFF', "No location keys", "Key rotations only; the root keeps whatever location it has"),
)
_target_items = []  # Blender keeps only pointers to enum strings: hold them here


def armature_target_items(self, context):
    """Active armature first (the default), other armatures, then "New SMPL armature"."""
    active = context.active_object if context is not None else None
    names = sorted(o.name for o in bpy.data.objects if o.type == 'ARMATURE')
    if active is not None and active.type == 'ARMATURE':
        names.remove(active.name)
        names.insert(0, active.name)
    _target_items[:] = [(n, n, f"Key the take(s) onto {n}") for n in names] + [NEW_ITEM]
    return _target_items


def run_bake(op, context, paths, bvh_dir=None):
    """Shared by the import and batch operators: bake, progress, report. Returns the operator set."""
    try:
        engine = baking.get_engine(baking.preferred_model(op.model_path), smooth=op.smoothing,
                                   foot_lock=op.foot_lock, anchor=op.anchoring, mirror=op.mirror)
    except GaipError as exc:
        op.report({'ERROR'}, str(exc))
        return {'CANCELLED'}
    target = baking.NEW if op.target == NEW_ITEM[0] else op.target
    wm = context.window_manager
    wm.progress_begin(0, max(1, len(paths)))
    try:
        results, obj = baking.bake_files(context.scene, paths, engine, op.mode.lower(), target, op.scheme,
                                         progress=lambda i, n, p: wm.progress_update(i), bvh_dir=bvh_dir,
                                         translation=op.translation.lower(), floor=op.floor)
    except GaipError as exc:  # the target armature is unusable: nothing was baked
        op.report({'ERROR'}, str(exc))
        return {'CANCELLED'}
    finally:
        wm.progress_end()
    lines = baking.summary_lines(results)
    for line in lines[:-1]:
        print(f"[GAIP] {line}")
    failed = [r for r in results if not r.ok]
    for r in failed:
        op.report({'WARNING'}, r.error or r.bvh_error)
    for r in results:
        if r.ok and r.notes:  # dropped records, gaps, invalid samples: the user must see them
            op.report({'WARNING'}, f"{r.name}: " + "; ".join(r.notes))
    for note in dict.fromkeys(r.translation_note for r in results if r.translation_note):
        op.report({'INFO'}, note)  # "baked in place": once per run
    if obj is not None and any(not r.error for r in results):
        select_only(context, obj)
        context.scene.frame_set(context.scene.frame_start)
    if not any(not r.error for r in results):
        op.report({'ERROR'}, results[0].error if len(results) == 1 else lines[-1])
        return {'CANCELLED'}
    op.report({'WARNING'} if failed else {'INFO'}, lines[-1])
    return {'FINISHED'}


class BakeSettings:
    """Properties the import and batch operators share."""
    mode: bpy.props.EnumProperty(name="Mode", items=MODE_ITEMS, default='OFFLINE')
    target: bpy.props.EnumProperty(name="Armature", items=armature_target_items,
                                   description="Armature to key, or a new SMPL armature")
    scheme: bpy.props.EnumProperty(name="New armature bones", items=SCHEME_ITEMS, default='smpl')
    model_path: bpy.props.StringProperty(name="Model", subtype='FILE_PATH', default="",
                                         description="ONNX model with its .json card beside it "
                                                     "(empty: the shipped model)")
    translation: bpy.props.EnumProperty(name="Root translation", items=TRANSLATION_ITEMS, default='ON')
    floor: bpy.props.BoolProperty(name="Keep feet above the floor", default=False,
                                  description="Never let a foot sink below the rest pose's floor "
                                              "(off: heights come from the estimate alone)")
    smoothing: bpy.props.FloatProperty(name="Smoothing", default=DEFAULT_SIGMA, min=0.0, max=5.0, step=25,
                                       description="Gaussian over time on the solved pose, sigma in frames "
                                                   "(0: the network's raw output)")
    foot_lock: bpy.props.BoolProperty(name="Foot lock", default=True,
                                      description="Keep a foot that is on the ground where it landed, by turning "
                                                  "hip and knee (with root translation only)")
    anchoring: bpy.props.FloatProperty(name="Sensor anchoring", default=DEFAULT_STRENGTH, min=0.0, max=1.0,
                                       subtype='FACTOR',
                                       description="How far each bone that wears a sensor (forearms, lower legs, "
                                                   "head) turns to the orientation its sensor measures (0: as "
                                                   "the network predicts it)")
    mirror: bpy.props.BoolProperty(name="Mirror mean", default=True,
                                   description="Offline: also solve the take's mirror image and average the two "
                                               "(a better pose for twice the model's work; online never mirrors)")

    def draw_settings(self, layout):
        layout.prop(self, "mode", expand=False)
        layout.prop(self, "target")
        if self.target == NEW_ITEM[0]:
            layout.prop(self, "scheme")
        layout.prop(self, "model_path")
        layout.prop(self, "smoothing")
        layout.prop(self, "anchoring")
        if self.mode == 'OFFLINE':
            layout.prop(self, "mirror")
        layout.prop(self, "translation")
        if self.translation == 'ON':
            layout.prop(self, "floor")
            layout.prop(self, "foot_lock")


class GAIP_OT_import_imu_take(BakeSettings, bpy.types.Operator, ImportHelper):
    bl_description = f"Bake six-IMU recordings ({formats.listing()}) to one Action per take"
    bl_idname = "gaip.import_imu_take"
    bl_label = "Import IMU take (GAIP)"
    bl_options = {'REGISTER', 'UNDO'}

    filter_glob: bpy.props.StringProperty(default=formats.file_glob(), options={'HIDDEN'})
    files: bpy.props.CollectionProperty(type=bpy.types.OperatorFileListElement,
                                        options={'HIDDEN', 'SKIP_SAVE'})
    directory: bpy.props.StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT'

    def draw(self, context):
        self.draw_settings(self.layout)

    def selected_paths(self):
        import os
        names = [f.name for f in self.files if f.name]
        if names and self.directory:
            return [os.path.join(self.directory, n) for n in names]
        return [self.filepath] if self.filepath else []

    def execute(self, context):
        paths = self.selected_paths()
        if not paths:
            self.report({'ERROR'}, "no file selected")
            return {'CANCELLED'}
        return run_bake(self, context, paths)


def menu_func_import(self, context):
    self.layout.operator(GAIP_OT_import_imu_take.bl_idname, text="IMU take (GAIP)")


CLASSES = (GAIP_OT_import_imu_take,)

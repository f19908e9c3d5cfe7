"""Live capture operators: connect / disconnect, calibration wizard, record / stop, and the take list
(rename, delete, re-bake, re-solve offline). Settings and takes live in `scene.gaip_live`.

The capture itself runs in gaip_blender.live.LiveSession (threads, no bpy): it writes every frame to
the take file while recording, whatever Blender's main thread does. These operators only start and
stop it; blender.live_tick applies the live pose. At Stop the take's online poses become an Action
named after the take (the timeline's online keys); "Re-solve offline" replaces that Action's keys with
the offline bidirectional solve of the same file (blender.baking.bake_file, the bake path's own
function), keeping the Action (and every user of it).
"""
import os
import re
from pathlib import Path

import bpy

from ..gaip_blender.errors import GaipError, InputError
from ..gaip_blender.skeleton import IMU_NAMES
from ..gaip_blender.importers import formats
from ..gaip_blender.output_smoothing import DEFAULT_SIGMA
from ..gaip_blender.sensor_anchor import DEFAULT_STRENGTH
from ..gaip_blender.takefile import EXTENSION
from ..blender import baking, live_runtime, live_tick
from .bake import TRANSLATION_ITEMS
from ..blender.live_takes import (finish_recording, next_take_path, port_specs, prefill_from_preferences,
                                  safe_name, settings, takes_folder, target_armature)
from ..gaip_blender.devices import protocols

ALIGNMENT_ITEMS = (
    ('model', "Axes along the body", "Held sensor: x to the performer's left, y up, z forward"),
    ('flat', "Lying flat", "Held sensor lying face up: x to the performer's right, y forward"),
)
REBAKE_ITEMS = (
    ('OFFLINE', "Offline", "Bidirectional solve of the whole take (best quality)"),
    ('ONLINE', "Online", "Exactly the live protocol (20 past + 5 future frames)"),
)
DELETED_FOLDER = "deleted"


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


class GAIP_PG_take(bpy.types.PropertyGroup):
    name: bpy.props.StringProperty(name="Take")
    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH', description=f"The take file ({EXTENSION})")
    frames: bpy.props.IntProperty(name="Frames", description="Frames in the take file")
    action: bpy.props.StringProperty(name="Action", description="Action holding the take's keys (empty: none yet)")
    mode: bpy.props.StringProperty(name="Keys", description="online (live) or offline (re-solved)")


class GAIP_PG_live(bpy.types.PropertyGroup):
    protocol: bpy.props.EnumProperty(name="Protocol", items=protocols.enum_items(),
                                      default=protocols.get(protocols.GAIP).enum_key,
                                      description="Serial protocol of the sensors")
    ports: bpy.props.StringProperty(
        name="Ports", description="GAIP or HiPNUC hub: one device path or URL (socket://host:port). WitMotion: six, "
        "comma-separated, in sensor order: left forearm, right forearm, left lower leg, right lower leg, head, "
        "pelvis")
    model_path: bpy.props.StringProperty(name="Model", subtype='FILE_PATH',
                                         description="ONNX model with its card (empty: the shipped model)")
    target: bpy.props.PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                                      description="Armature the live pose and the takes' keys go to")
    translation: bpy.props.EnumProperty(name="Root translation", items=TRANSLATION_ITEMS, default='ON',
                                        description="Live preview, takes and their re-solves: the root moves "
                                        "through the scene, stays in place, or gets no location keys")
    floor: bpy.props.BoolProperty(name="Keep feet above the floor", default=False,
                                  description="Never let a foot sink below the rest pose's floor (applies from "
                                              "the next connect and to re-solves)")
    smoothing: bpy.props.FloatProperty(name="Smoothing", default=DEFAULT_SIGMA, min=0.0, max=5.0, step=25,
                                       description="Gaussian over time on the live pose and the re-solves, sigma "
                                       "in frames (0: the network's raw output; no added latency; applies from the "
                                       "next connect)")
    foot_lock: bpy.props.BoolProperty(name="Foot lock", default=True,
                                      description="Keep a foot that is on the ground where it landed, by turning "
                                                  "hip and knee (with root translation; applies from the next "
                                                  "connect and to re-solves)")
    anchoring: bpy.props.FloatProperty(name="Sensor anchoring", default=DEFAULT_STRENGTH, min=0.0, max=1.0,
                                       subtype='FACTOR',
                                       description="How far each bone that wears a sensor (forearms, lower legs, "
                                                   "head) turns to the orientation its sensor measures (0: as the "
                                                   "network predicts it; applies from the next connect and to "
                                                   "re-solves)")
    mirror: bpy.props.BoolProperty(name="Mirror mean", default=True,
                                   description="Offline re-solves also solve the take's mirror image and key the "
                                               "mean of the two (a better pose for twice the model's work; the "
                                               "live preview never mirrors)")
    takes_dir: bpy.props.StringProperty(name="Takes folder", subtype='DIR_PATH',
                                        description="Where takes are written (empty: the preferences' take folder, "
                                        "else gaip_takes beside the .blend, or in Blender's user data folder "
                                        "for an unsaved file)")
    take_name: bpy.props.StringProperty(name="Take name", default="take",
                                        description="Name of the next take; files are numbered <name>_001, _002, ...")
    countdown_s: bpy.props.FloatProperty(name="Countdown", default=3.0, min=0.0, max=30.0, unit='TIME_ABSOLUTE',
                                         description="Seconds before the heading hold starts")
    hold_s: bpy.props.FloatProperty(name="Hold", default=3.0, min=0.5, max=30.0, unit='TIME_ABSOLUTE',
                                    description="Seconds the held sensor is kept still (heading hold)")
    transition_s: bpy.props.FloatProperty(name="Transition", default=3.0, min=0.0, max=30.0,
                                          unit='TIME_ABSOLUTE',
                                          description="Seconds to strap the sensor back on and get into the T-pose")
    tpose_s: bpy.props.FloatProperty(name="T-pose", default=3.0, min=0.5, max=30.0, unit='TIME_ABSOLUTE',
                                     description="Seconds the T-pose is held still")
    hold_alignment: bpy.props.EnumProperty(name="Held sensor", items=ALIGNMENT_ITEMS, default='model',
                                            description="How the pelvis sensor is held during the heading hold")
    sim_take: bpy.props.StringProperty(name="Simulator take", subtype='FILE_PATH',
                                       description=f"IMU file the simulator streams (a calibrated {EXTENSION} or any of "
                                       f"{formats.listing()})")
    takes: bpy.props.CollectionProperty(type=GAIP_PG_take, description="Takes recorded or found in the takes folder")
    takes_index: bpy.props.IntProperty(name="Take", default=-1, description="The selected take")


# -- helpers ---------------------------------------------------------------------------------------
def _session_or_report(op):
    sess = live_runtime.get().session
    if sess is None:
        op.report({'ERROR'}, "not connected: press Connect first")
    return sess


def _take_item(op, context):
    s = settings(context)
    i = op.index if op.index >= 0 else s.takes_index
    if not 0 <= i < len(s.takes):
        op.report({'ERROR'}, "no take selected")
        return None, None
    return i, s.takes[i]


# -- connection ------------------------------------------------------------------------------------
class GAIP_OT_live_connect(bpy.types.Operator):
    """Open the sensor ports and start live preview (and the engine, if a model is available)"""
    bl_idname = "gaip.live_connect"
    bl_label = "Connect"

    @classmethod
    def unregister(cls):
        """The add-on is disabled: close ports and threads (a take being recorded is closed, kept)."""
        rt = live_runtime.get()
        if rt.session is not None:
            rt.session.stop()
        if rt.simulator is not None:
            rt.simulator.close()
        live_tick.stop_timer()
        rt.reset()

    def execute(self, context):
        from ..gaip_blender.live.session import LiveSession
        rt = live_runtime.get()
        if rt.session is not None:
            self.report({'WARNING'}, "already connected")
            return {'CANCELLED'}
        s = settings(context)
        prefill_from_preferences(s)
        try:
            specs = port_specs(s)
        except GaipError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        engine = None
        try:
            engine = baking.get_engine(baking.preferred_model(s.model_path), smooth=s.smoothing,
                                       foot_lock=s.foot_lock, anchor=s.anchoring)
        except GaipError as exc:
            self.report({'WARNING'}, f"live preview is off (recording still works): {exc}")
        sess = LiveSession(specs, engine=engine)
        sess.floor = s.floor
        sess.start()
        if engine is not None and engine.translation is None and s.translation == 'ON':
            self.report({'INFO'}, f"live preview stays in place: {engine.translation_note}")
        sim = rt.simulator
        rt.reset()
        rt.session, rt.simulator = sess, sim
        obj = target_armature(context)
        rt.target = obj.name if obj is not None else ""
        live_tick.start_timer()
        self.report({'INFO'}, f"connecting to {', '.join(p.path for p in specs)}"
                              + ("" if rt.target else "; no armature: choose one to see the live pose"))
        return {'FINISHED'}


class GAIP_OT_live_disconnect(bpy.types.Operator):
    """Close the ports (a take being recorded is finished and kept first)"""
    bl_idname = "gaip.live_disconnect"
    bl_label = "Disconnect"

    def execute(self, context):
        rt = live_runtime.get()
        sess = rt.session
        if sess is None:
            return {'CANCELLED'}
        rec = sess.stop()
        if rec is not None:
            finish_recording(context, rec)
        if rt.simulator is not None:
            rt.simulator.close()
        live_tick.stop_timer()
        rt.reset()
        return {'FINISHED'}


class GAIP_OT_live_simulator(bpy.types.Operator):
    """Stream a take through simulated sensors over pseudo-terminals (try live capture without hardware)"""
    bl_idname = "gaip.live_simulator"
    bl_label = "Start simulator"

    def execute(self, context):
        from ..gaip_blender.devices.simulator_input import load_motion
        from ..gaip_blender.devices.simulator import Simulator
        rt = live_runtime.get()
        s = settings(context)
        if rt.simulator is not None:
            rt.simulator.close()
            rt.simulator = None
        if not s.sim_take:
            self.report({'ERROR'}, "choose a take for the simulator to stream")
            return {'CANCELLED'}
        try:
            ori, acc, valid, fps = load_motion(bpy.path.abspath(s.sim_take))
            sim = Simulator(ori, acc, fps, protocol=protocols.get(s.protocol).name,
                            hold_s=s.countdown_s + s.hold_s + 0.5 * s.transition_s,
                            tpose_s=0.5 * s.transition_s + s.tpose_s + 1.0, loop=True, valid=valid)
            sim.start()
        except (GaipError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        rt.simulator = sim
        s.ports = ", ".join(sim.paths)
        self.report({'INFO'}, f"simulator streaming on {s.ports}: connect, then calibrate right away")
        return {'FINISHED'}


# -- calibration -----------------------------------------------------------------------------------
class GAIP_OT_live_calibrate(bpy.types.Operator):
    """Two-step calibration with a countdown: hold the pelvis sensor still in a known alignment, then a T-pose"""
    bl_idname = "gaip.live_calibrate"
    bl_label = "Calibrate"

    def execute(self, context):
        sess = _session_or_report(self)
        if sess is None:
            return {'CANCELLED'}
        s = settings(context)
        st = sess.begin_calibration(s.countdown_s, s.hold_s, s.transition_s, s.tpose_s,
                                    hold_alignment=s.hold_alignment)
        live_runtime.get().message = st["instruction"]
        return {'FINISHED'}


class GAIP_OT_live_calibrate_cancel(bpy.types.Operator):
    """Stop the calibration countdown (the previous calibration stays in force)"""
    bl_idname = "gaip.live_calibrate_cancel"
    bl_label = "Cancel calibration"

    def execute(self, context):
        sess = _session_or_report(self)
        if sess is None:
            return {'CANCELLED'}
        sess.cancel_calibration()
        return {'FINISHED'}


# -- recording -------------------------------------------------------------------------------------
class GAIP_OT_live_record(bpy.types.Operator):
    """Record the raw sensor stream (with calibration) to a new take file"""
    bl_idname = "gaip.live_record"
    bl_label = "Record"

    def execute(self, context):
        sess = _session_or_report(self)
        if sess is None:
            return {'CANCELLED'}
        s = settings(context)
        try:
            path = sess.record(next_take_path(s))
        except GaipError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        live_runtime.get().take_error = ""
        if sess.calibration is None:
            self.report({'WARNING'}, f"recording {path.name} uncalibrated: calibrate before it can be solved")
        else:
            self.report({'INFO'}, f"recording {path}")
        return {'FINISHED'}


class GAIP_OT_live_stop(bpy.types.Operator):
    """Stop recording: the take is closed, listed, and its online poses keyed on the timeline"""
    bl_idname = "gaip.live_stop"
    bl_label = "Stop"

    def execute(self, context):
        sess = _session_or_report(self)
        if sess is None or not (sess.recording or sess.recording_failed):
            if sess is not None:
                self.report({'WARNING'}, "not recording")
            return {'CANCELLED'}
        rec = sess.stop_recording()
        try:
            item, action = finish_recording(context, rec)
        except GaipError as exc:
            self.report({'ERROR'}, f"take kept in {rec.path}, but keying failed: {exc}")
            return {'CANCELLED'}
        if rec.error:
            self.report({'ERROR'}, rec.error)
        msg = f"take {item.name}: {rec.frames} frames in {rec.path}"
        self.report({'INFO'}, msg + (f", online keys in Action {action.name!r}" if action is not None else
                                     " (no online keys: no model or no armature)"))
        return {'FINISHED'}


class GAIP_OT_live_report(bpy.types.Operator):
    """Report a live capture error in Blender's status bar and Info log (used by the live tick)"""
    bl_idname = "gaip.live_report"
    bl_label = "Report live capture error"
    bl_options = {'INTERNAL'}

    message: bpy.props.StringProperty(name="Message", description="The error to report",
                                      options={'SKIP_SAVE'})

    def execute(self, context):
        self.report({'ERROR'}, self.message)
        return {'FINISHED'}


# -- takes -----------------------------------------------------------------------------------------
class TakeIndex:
    index: bpy.props.IntProperty(name="Take", default=-1, description="Take list index (-1: the selected one)")


class GAIP_OT_take_rename(TakeIndex, bpy.types.Operator):
    """Rename a take: its file and its Action"""
    bl_idname = "gaip.take_rename"
    bl_label = "Rename take"
    bl_options = {'REGISTER', 'UNDO'}

    name: bpy.props.StringProperty(name="New name", description="New name of the take's file and Action")

    def invoke(self, context, event):
        i, item = _take_item(self, context)
        if item is None:
            return {'CANCELLED'}
        self.name = item.name
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        i, item = _take_item(self, context)
        if item is None:
            return {'CANCELLED'}
        new = safe_name(self.name)
        old_path = Path(item.filepath)
        new_path = old_path.with_name(new + EXTENSION)
        if new == item.name:
            return {'CANCELLED'}
        if new_path.exists() or (new in bpy.data.actions and new != item.action):
            self.report({'ERROR'}, f"a take or Action called {new!r} already exists")
            return {'CANCELLED'}
        if old_path.exists():
            os.rename(old_path, new_path)
        action = bpy.data.actions.get(item.action) if item.action else None
        if action is not None:
            action.name = new
            item.action = action.name
        item.name, item.filepath = new, str(new_path)
        return {'FINISHED'}


class GAIP_OT_take_delete(TakeIndex, bpy.types.Operator):
    """Remove a take from the list and its Action; the file is moved to the takes' "deleted" folder"""
    bl_idname = "gaip.take_delete"
    bl_label = "Delete take"
    bl_options = {'REGISTER', 'UNDO'}

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        i, item = _take_item(self, context)
        if item is None:
            return {'CANCELLED'}
        path = Path(item.filepath)
        if path.exists():
            bin_dir = path.parent / DELETED_FOLDER
            bin_dir.mkdir(exist_ok=True)
            dest, k = bin_dir / path.name, 1
            while dest.exists():
                dest, k = bin_dir / f"{path.stem}.{k}{path.suffix}", k + 1
            os.replace(path, dest)
        action = bpy.data.actions.get(item.action) if item.action else None
        if action is not None:
            bpy.data.actions.remove(action)
        s = settings(context)
        s.takes.remove(i)
        s.takes_index = min(s.takes_index, len(s.takes) - 1)
        return {'FINISHED'}


def rebake(op, context, mode):
    """Solve a listed take again (offline or online) and replace its Action's keys."""
    i, item = _take_item(op, context)
    if item is None:
        return {'CANCELLED'}
    obj = target_armature(context)
    if obj is None:
        action = bpy.data.actions.get(item.action) if item.action else None
        users = [o for o in bpy.data.objects if o.type == 'ARMATURE' and o.animation_data
                 and o.animation_data.action == action] if action is not None else []
        obj = users[0] if users else None
    if obj is None:
        op.report({'ERROR'}, "choose an armature (Live > Armature) to key the take onto")
        return {'CANCELLED'}
    s = settings(context)
    try:
        engine = baking.get_engine(baking.preferred_model(s.model_path), smooth=s.smoothing,
                                   foot_lock=s.foot_lock, anchor=s.anchoring, mirror=s.mirror)
    except GaipError as exc:
        op.report({'ERROR'}, str(exc))
        return {'CANCELLED'}
    res = baking.bake_file(context.scene, item.filepath, engine, mode.lower(), obj, item.action or item.name,
                           translation=s.translation.lower(), floor=s.floor)
    if res.error:
        op.report({'ERROR'}, res.error)
        return {'CANCELLED'}
    item.action, item.mode, item.frames = res.action, mode.lower(), res.frames
    baking.set_scene_timing(context.scene, res.scene_fps, res.frame_end)
    op.report({'INFO'}, f"{item.name}: {res.frames} frames solved {mode.lower()} into Action {res.action!r}")
    return {'FINISHED'}


class GAIP_OT_take_rebake(TakeIndex, bpy.types.Operator):
    """Solve the take's file again and replace its Action's keys"""
    bl_idname = "gaip.take_rebake"
    bl_label = "Re-bake take"
    bl_options = {'REGISTER', 'UNDO'}

    mode: bpy.props.EnumProperty(name="Mode", items=REBAKE_ITEMS, default='ONLINE',
                                  description="Solve the take offline (whole take) or online (the live protocol)")

    def execute(self, context):
        return rebake(self, context, self.mode)


class GAIP_OT_take_resolve_offline(TakeIndex, bpy.types.Operator):
    """Replace the take's online keys with the offline bidirectional solve of its recorded frames"""
    bl_idname = "gaip.take_resolve_offline"
    bl_label = "Re-solve offline"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        return rebake(self, context, 'OFFLINE')


class GAIP_OT_takes_refresh(bpy.types.Operator):
    """List take files of the takes folder that are not listed yet (e.g. after a crash)"""
    bl_idname = "gaip.takes_refresh"
    bl_label = "Find takes"

    def execute(self, context):
        from ..gaip_blender.takefile import read_take
        s = settings(context)
        folder = takes_folder(s)
        known = {Path(t.filepath).resolve() for t in s.takes}
        added = 0
        for path in sorted(folder.glob("*" + EXTENSION)):
            if path.resolve() in known:
                continue
            try:
                n = len(read_take(path))
            except GaipError as exc:
                self.report({'WARNING'}, str(exc))
                continue
            item = s.takes.add()
            item.name, item.filepath, item.frames = path.stem, str(path), n
            item.action = path.stem if path.stem in bpy.data.actions else ""
            added += 1
        self.report({'INFO'}, f"{added} take(s) added from {folder}")
        return {'FINISHED'}


CLASSES = (GAIP_PG_take, GAIP_PG_live, GAIP_OT_live_connect, GAIP_OT_live_disconnect, GAIP_OT_live_simulator,
           GAIP_OT_live_calibrate, GAIP_OT_live_calibrate_cancel, GAIP_OT_live_record, GAIP_OT_live_stop,
           GAIP_OT_live_report,
           GAIP_OT_take_rename, GAIP_OT_take_delete, GAIP_OT_take_rebake, GAIP_OT_take_resolve_offline,
           GAIP_OT_takes_refresh)
PROPERTIES = (("Scene", "gaip_live", lambda: bpy.props.PointerProperty(
    type=GAIP_PG_live, description="GAIP live capture settings and takes of this scene")),)

"""The live capture's scene-side helpers: settings, ports, take names and folders, and turning a
stopped recording into a take list entry with its Action (operators/live.py calls these)."""
import re
from pathlib import Path

import bpy

from ..gaip_blender.devices import protocols
from ..gaip_blender.errors import InputError
from ..gaip_blender.skeleton import IMU_NAMES
from ..gaip_blender.takefile import EXTENSION
from . import baking, live_runtime


def settings(context):
    return context.scene.gaip_live


def port_specs(s):
    """PortSpec list from the settings; InputError naming what is wrong."""
    from ..gaip_blender.devices.rig import specs_for_ports
    paths = [p.strip() for p in re.split(r"[,;\n]", s.ports) if p.strip()]
    proto = protocols.get(s.protocol)
    if proto.hub:
        if len(paths) != 1:
            raise InputError(f"{proto.device} needs one port, got {len(paths)}", field="ports")
    elif len(paths) != len(IMU_NAMES):
        raise InputError(f"{proto.device} needs {len(IMU_NAMES)} ports in sensor order "
                         f"({', '.join(IMU_NAMES)}), got {len(paths)}", field="ports")
    return specs_for_ports(proto.name, paths)


def prefill_from_preferences(s):
    """An empty Ports field takes the preferences' port and protocol (the user's usual sensors)."""
    prefs = baking.preferences()
    if prefs is not None and prefs.port and not s.ports.strip():
        s.protocol = protocols.get(prefs.protocol).enum_key
        s.ports = prefs.port


def takes_folder(s):
    """The scene's Takes folder, else the preferences' take folder, else gaip_takes beside the .blend
    (Blender's user data folder for an unsaved file)."""
    if s.takes_dir:
        return Path(bpy.path.abspath(s.takes_dir))
    prefs = baking.preferences()
    if prefs is not None and prefs.take_folder:
        return Path(bpy.path.abspath(prefs.take_folder))
    if bpy.data.filepath:
        return Path(bpy.path.abspath("//gaip_takes"))
    return Path(bpy.utils.user_resource('DATAFILES', path="gaip_takes", create=True))


def safe_name(name):
    from ..gaip_blender.take_solve import take_name
    cleaned = re.sub(r"[^\w\-. ]+", "_", name).strip(" .") or "take"
    return take_name(cleaned + EXTENSION)


def next_take_path(s):
    """A file name no take file and no Action uses yet: <name>_001.gtake, _002, ..."""
    folder = takes_folder(s)
    base = safe_name(s.take_name)
    for k in range(1, 10000):
        name = f"{base}_{k:03d}"
        if not (folder / (name + EXTENSION)).exists() and name not in bpy.data.actions:
            return folder / (name + EXTENSION)
    raise InputError("no free take name left", path=folder)


def target_armature(context):
    """The live target, else the settings' armature, else the active armature (or None)."""
    obj = live_runtime.get().target_object() or settings(context).target
    if obj is None and context.active_object is not None and context.active_object.type == 'ARMATURE':
        obj = context.active_object
    return obj


def finish_recording(context, rec):
    """A stopped Recording -> take list entry, and its online poses as the take's Action."""
    from ..gaip_blender.take_solve import SolvedTake, take_name
    from ..gaip_blender.takefile import read_take
    s = settings(context)
    item = s.takes.add()
    item.name = take_name(rec.path)
    item.filepath = str(rec.path)
    item.frames = rec.frames
    item.mode = ""
    s.takes_index = len(s.takes) - 1
    obj = target_armature(context)
    if rec.poses is None or obj is None or not rec.frames:
        return item, None
    take = read_take(rec.path)
    n = min(len(take), len(rec.poses))
    sess_fps = take.fps
    trans = getattr(rec, "trans", None)
    solved = SolvedTake(path=str(rec.path), name=item.name, fps=sess_fps, pose=rec.poses[:n],
                        filled=~take.valid[:n], mode="online", source_fps=sess_fps,
                        notes=[f"{rec.missing_poses} poses held"] if rec.missing_poses else [],
                        trans=None if trans is None else trans[:n])
    action = baking.write_take_action(obj, solved, translation=s.translation.lower())
    action["gaip_live"] = True
    item.action = action.name
    item.mode = "online"
    baking.set_scene_timing(context.scene, action["gaip_scene_fps"], action["gaip_frame_end"])
    return item, action



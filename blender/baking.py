"""Baking IMU files to Actions: the plain functions behind the import operator, the batch operator,
the `bake` command and the benchmark (docs/baking.md).

Per file: import + solve (gaip_blender.take_solve, no bpy) -> SMPL rotations -> pose-bone quaternions
through the target armature's rest matrices (armature.ArmatureMap) -> one Action named after the take,
written by keyframing.write_pose_action (bulk, atomic replace). Everything that can fail runs before
the Action is touched, and the write itself is atomic, so a failing file never leaves a half-written
Action and never harms the one it would have replaced. A new SMPL armature is only created once the
first file has been solved.

Root translation (`translation`, root_motion.KEY_MODES): "on" keys the root bone's location from the
estimate (converted into the armature's space and scaled to its size by ArmatureMap), "inplace" keys
it at its rest position on every frame, "off" writes no location keys at all (the root keeps whatever
location it has). "on" with a model that has no translation model bakes in place and says so once
per run (`BakeResult.translation_note`, one line of summary_lines).
"""
import time
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import numpy as np

from ..gaip_blender.errors import GaipError, InputError
from ..gaip_blender.importers import formats, is_imu_file
from ..gaip_blender.root_motion import KEY_MODES
from ..gaip_blender.take_solve import MAX_NAME, solve_take, take_name
from .armature import ArmatureMap, build_smpl_armature
from .export_take import export_bvh
from .keyframing import write_pose_action

NEW = "new"  # target meaning "create an SMPL armature"
BESIDE = "beside"  # bvh_dir meaning "next to each input file"
NEW_ARMATURE_NAME = "SMPL"
FRAME_START = 1
_ENGINES = {}


def preferences():
    """The extension's preferences, or None when it is not enabled as an add-on (tests, the CLI)."""
    from .preferences import get_preferences
    try:
        return get_preferences()
    except AttributeError:  # no context preferences (some command-line runs): the defaults
        return None


def preferred_model(path=""):
    """The model file to use: `path` (an operator's or the live settings' Model) when set, else the
    preferences' model file when set, else None (the shipped models/gaip.onnx)."""
    if path:
        return bpy.path.abspath(path)
    prefs = preferences()
    if prefs is not None and prefs.model_file:
        return bpy.path.abspath(prefs.model_file)
    return None


def action_fps(solve_fps):
    """Frame rate Actions are keyed at: the preferences' fps when enabled, else the solve's own."""
    prefs = preferences()
    return float(prefs.fps) if prefs is not None and prefs.fps > 0 else float(solve_fps)


def get_engine(model_path=None, threads=1, smooth=None, foot_lock=True, anchor=None, mirror=None):
    """The verified engine for model_path (default: the shipped models/gaip.onnx), cached per file
    state and settings so a re-bake does not re-hash and re-open the model. smooth: the output
    smoothing sigma in frames (None: the engine's default; 0: off). foot_lock: lock planted feet by leg
    IK (gaip_blender.foot_lock) when the root is translated. anchor: sensor anchoring strength
    (gaip_blender.sensor_anchor; None: the engine's default; 0: off). mirror: offline solves average the
    take's solve with its mirror image's (gaip_blender.mirror_mean; None: the engine's default). Raises
    ModelError."""
    from ..gaip_blender.engine import Engine
    from ..gaip_blender.model_card import DEFAULT_MODEL

    path = Path(model_path) if model_path else DEFAULT_MODEL
    try:
        st = path.stat()
        card = path.with_suffix(".json").stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size, card.st_mtime_ns, int(threads),
               None if smooth is None else float(smooth), bool(foot_lock), None if anchor is None else float(anchor),
               None if mirror is None else bool(mirror))
    except OSError:
        key = None  # let Engine raise its own, helpful error
    if key is not None and key in _ENGINES:
        return _ENGINES[key]
    engine = Engine(path, threads=threads, smooth=smooth, foot_lock=foot_lock, anchor=anchor, mirror=mirror)
    if key is not None:
        _ENGINES.clear()
        _ENGINES[key] = engine
    return engine


@dataclass
class BakeResult:
    path: str
    name: str = ""
    action: str = ""  # name of the written Action
    armature: str = ""
    frames: int = 0
    fps: float = 0.0
    filled: int = 0
    notes: list = field(default_factory=list)
    error: str = ""  # the take was not baked
    bvh: str = ""  # BVH file written
    bvh_error: str = ""  # baked, but the BVH export failed
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)  # {"import", "solve", "key"} seconds
    scene_fps: float = 0.0  # rate the Action is keyed at (preferences' fps, else the model's)
    frame_end: int = 0  # last keyed frame
    translation: str = ""  # what the root's location keys are: "on" (estimated), "inplace", "off" (none)
    translation_note: str = ""  # why "on" was asked for but the take was baked in place

    @property
    def ok(self):
        return not self.error and not self.bvh_error


def find_armature(name):
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != 'ARMATURE':
        have = sorted(o.name for o in bpy.data.objects if o.type == 'ARMATURE')
        raise InputError(f"no armature called {name!r} (armatures: {', '.join(have) or 'none'}; "
                         "use 'new' to create an SMPL armature)", field="armature")
    ArmatureMap(obj)  # refuse an armature without SMPL bones before any file is solved
    return obj


def new_armature(scene, name=NEW_ARMATURE_NAME, scheme="smpl"):
    return build_smpl_armature(scene.collection, name, scheme)


def set_scene_timing(scene, fps, frame_end, frame_start=FRAME_START):
    """Scene fps (integer fps + fps_base for fractional rates) and frame range."""
    whole = max(1, int(round(fps)))
    scene.render.fps = whole
    scene.render.fps_base = whole / float(fps)
    scene.frame_start = int(frame_start)
    scene.frame_end = int(frame_end)


def key_translation(solved, translation):
    """(trans (T,3) or None, mode keyed): "on" without an estimate falls back to "inplace"."""
    if translation not in KEY_MODES:
        raise InputError(f"translation must be one of {', '.join(KEY_MODES)}, not {translation!r}",
                         field="translation")
    trans = getattr(solved, "trans", None)
    if translation == "on" and trans is not None:
        return np.asarray(trans, dtype=np.float64), "on"
    if translation == "off":
        return None, "off"
    return np.zeros((len(solved), 3)), "inplace"


def write_take_action(obj, solved, action_name=None, amap=None, translation="on"):
    """Key one solved take onto obj; returns the Action. Raises before touching anything on bad data.
    translation: "on" | "inplace" | "off" (module doc); the Action's `gaip_translation` says which."""
    amap = amap or ArmatureMap(obj)
    trans, keyed = key_translation(solved, translation)
    bone_quats, loc = amap.convert(solved.pose.astype(np.float64), trans)
    fps = action_fps(solved.fps)  # another scene rate than the model's: keys keep their times
    frames = FRAME_START + np.arange(len(solved), dtype=np.float64) * (fps / float(solved.fps))
    action = write_pose_action(obj, action_name or solved.name, bone_quats, frames, root_locations=loc,
                               root_bone=amap.root if loc is not None else None, replace=True)
    action["gaip_translation"] = keyed
    action["gaip_source"] = str(solved.path)
    action["gaip_mode"] = solved.mode
    action["gaip_fps"] = float(solved.fps)
    action["gaip_filled_samples"] = int(solved.filled.sum())
    action["gaip_scene_fps"] = fps
    action["gaip_frame_end"] = int(np.ceil(frames[-1] - 1e-6)) if len(frames) else FRAME_START
    action.use_fake_user = True  # several takes share one armature: keep the unassigned ones on save
    return action


def bake_file(scene, path, engine, mode, target, action_name=None, translation="on", floor=False):
    """Bake one file. target: an armature object, or a callable returning one (called only after the
    file solved: it may create the armature). translation: "on" | "inplace" | "off"; floor: keep the
    feet above the rest floor. Returns a BakeResult; never raises for a bad file."""
    t0 = time.perf_counter()
    res = BakeResult(path=str(path))
    try:
        kw = {} if translation == "on" else {"translation": False}
        if floor:
            kw["floor"] = True
        solved = solve_take(path, engine, mode, **kw)
        obj = target() if callable(target) else target
        t_key = time.perf_counter()
        action = write_take_action(obj, solved, action_name, translation=translation)
        res.translation = action["gaip_translation"]
        if translation == "on" and res.translation != "on":
            res.translation_note = solved.translation_note or "no root translation estimated: baked in place"
        res.timings = {**solved.seconds, "key": time.perf_counter() - t_key}
        res.name, res.action, res.armature = solved.name, action.name, obj.name
        res.frames, res.fps, res.filled, res.notes = len(solved), solved.fps, int(solved.filled.sum()), solved.notes
        res.scene_fps, res.frame_end = action["gaip_scene_fps"], action["gaip_frame_end"]
    except GaipError as exc:
        res.error = str(exc)
    except Exception as exc:  # a bug must not stop a batch; name it so it gets reported
        res.error = f"{path}: internal error ({type(exc).__name__}: {exc})"
    res.seconds = time.perf_counter() - t0
    return res


def bake_files(scene, paths, engine, mode="offline", target=NEW, scheme="smpl", name_suffix="",
               progress=None, set_scene=True, bvh_dir=None, translation="on", floor=False):
    """Bake several files onto one armature (one Action each). target: armature object, armature
    name, or NEW (an SMPL armature created on the first file that solves). progress(i, n, path) is
    called before each file. bvh_dir: None (no BVH), a folder, or BESIDE (next to each file): each
    baked take is exported there as <action>.bvh. The scene gets the model fps and a range covering
    the longest take. translation / floor: as bake_file. Returns (list of BakeResult, armature object
    or None)."""
    if translation not in KEY_MODES:
        raise InputError(f"translation must be one of {', '.join(KEY_MODES)}, not {translation!r}",
                         field="translation")
    paths = [Path(p) for p in paths]
    holder = {}
    if target == NEW or target is None:
        def target_fn():
            if "obj" not in holder:
                holder["obj"] = new_armature(scene, scheme=scheme)
            return holder["obj"]
    else:
        holder["obj"] = find_armature(target) if isinstance(target, str) else target
        target_fn = holder["obj"]
    results, used = [], set()
    for i, path in enumerate(paths):
        if progress is not None:
            progress(i, len(paths), path)
        name = _run_unique(take_name(path.stem + name_suffix + ".x"), used)
        res = bake_file(scene, path, engine, mode, target_fn, name, translation, floor)
        if res.ok and bvh_dir is not None:
            folder = path.parent if bvh_dir == BESIDE else Path(bvh_dir)
            try:
                res.bvh = str(export_bvh(holder["obj"], bpy.data.actions[res.action],
                                         folder / f"{res.action}.bvh", scene=scene))
            except Exception as exc:
                res.bvh_error = f"{path}: baked to Action {res.action!r}, but the BVH export failed ({exc})"
        results.append(res)
    done = [r for r in results if not r.error]
    obj = holder.get("obj")
    if set_scene and done:
        set_scene_timing(scene, done[-1].scene_fps, max(r.frame_end for r in done))
    return results, obj


def _run_unique(name, used):
    """Two files of one run with the same name (a/take.gtake, b/take.gtake) must not replace each
    other's Action: later ones get _2, _3, ... (deterministic for a sorted file list)."""
    unique, k = name, 1
    while unique in used:
        k += 1
        unique = f"{name[:MAX_NAME - 1 - len(str(k))]}_{k}"
    used.add(unique)
    return unique


def imu_files_in(folder, recursive=True):
    """Supported IMU files in a folder (sorted); an InputError if there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("no such folder", path=folder)
    it = folder.rglob("*") if recursive else folder.iterdir()
    found = sorted(p for p in it if p.is_file() and is_imu_file(p))
    if not found:
        raise InputError(f"no IMU files ({formats.listing()}) in this folder", path=folder)
    return found


def summary_lines(results):
    """Human-readable per-file lines and a total line."""
    lines = []
    for r in results:
        if r.ok:
            extra = (f", {r.filled} samples held" if r.filled else "") + (f", BVH {r.bvh}" if r.bvh else "")
            notes = "".join(f"; {n}" for n in r.notes)  # damage, gaps, invalid samples: never silent
            lines.append(f"ok      {r.path} -> Action {r.action!r} on {r.armature!r}: {r.frames} frames at "
                         f"{r.fps:g} fps{extra} ({r.seconds:.2f} s){notes}")
        else:
            lines.append(f"FAILED  {r.error or r.bvh_error}")
    for note in dict.fromkeys(r.translation_note for r in results if r.translation_note):
        lines.append(f"note    {note}")  # once per run, not once per file
    failed = sum(not r.ok for r in results)
    lines.append(f"{len(results) - failed} of {len(results)} files baked" + (f", {failed} failed" if failed else ""))
    return lines

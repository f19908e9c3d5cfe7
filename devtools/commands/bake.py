"""Bake IMU files to Actions in a .blend, headless (runs Blender's bpy in this process).

  python -m gaip_blender bake INPUT... --out takes.blend [--mode online|offline] [--armature NAME|new]
         [--bvh-dir DIR] [--fbx-dir DIR] [--model MODEL.onnx] [--scheme smpl|smplx|fbx] [--threads N]
         [--translation on|off|inplace] [--floor] [--smooth SIGMA] [--foot-lock on|off] [--anchor STRENGTH]

INPUT: IMU files (.gtake, DIP-IMU .pkl, Xsens .mvnx, .csv) or folders searched for them. Each file
becomes one Action named after it (its file name without extension) on one armature: `new` (default)
creates an SMPL armature, NAME uses that armature of the --out file (which is then opened first; an
existing --out file is always added to, and a take baked again replaces its Action). --bvh-dir also
exports every baked take with Blender's own BVH exporter, --fbx-dir with its FBX exporter
(armature + its meshes, the take's Action baked). A file that fails is reported and skipped;
a summary ends the run and the exit status is 1 if any file failed. The .blend is written atomically
(temporary file, then rename) and not at all when no file could be baked. Bakes into one --out take
turns through a lock file beside it (<out>.lock), and each keeps the Actions other bakes saved there
meanwhile (blender/blend_file.py). --translation (default on): on = the root moves through the scene
(estimated by the model's translation graph; a model without one bakes in place and says so once),
inplace = the root's location keyed at its rest position, off = no location keys. --floor keeps the
feet at or above the rest pose's floor (off by default: heights come from the estimate). --smooth sets
the output smoothing (a Gaussian of SIGMA frames over time on the pose; 0: the network's raw output).
--foot-lock (default on) keeps each foot the contact head puts on the ground where it landed, by IK of hip
and knee, whenever the root is translated (gaip_blender.foot_lock); off keys the legs as the pose has them.
--anchor sets the sensor anchoring strength (gaip_blender.sensor_anchor: each sensor bone turns that share of
the way to its measured orientation; default 1, 0: the network's own sensor bones).
"""
import sys
import time
from pathlib import Path

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.importers import formats
from gaip_mocap.gaip_blender.root_motion import KEY_MODES

from .anchor_option import add_anchor_argument
from .mirror_option import add_mirror_argument, mirror_of
from .foot_lock_option import add_foot_lock_argument, foot_lock_of
from .smooth_option import add_smooth_argument


def add_arguments(parser):
    parser.add_argument("inputs", nargs="+", type=Path, metavar="INPUT", help="IMU file or folder")
    parser.add_argument("--out", required=True, type=Path, help="the .blend to write (added to if it exists)")
    parser.add_argument("--mode", choices=("offline", "online"), default="offline",
                        help="offline: bidirectional, best quality (default); online: live-equivalent")
    parser.add_argument("--armature", default="new", metavar="NAME|new",
                        help="armature of --out to key, or 'new' for a new SMPL armature (default)")
    parser.add_argument("--bvh-dir", type=Path, default=None, metavar="DIR", help="also export each take to DIR/<take>.bvh")
    parser.add_argument("--fbx-dir", type=Path, default=None, metavar="DIR",
                        help="also export each take to DIR/<take>.fbx (armature, its meshes, the take's animation)")
    parser.add_argument("--model", type=Path, default=None, help="ONNX model, card beside it (default: shipped)")
    parser.add_argument("--scheme", choices=("smpl", "smplx", "fbx"), default="smpl",
                        help="bone names of a new armature (default smpl)")
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads (default 1)")
    parser.add_argument("--translation", choices=KEY_MODES, default="on",
                        help="root location keys: on = estimated (default), inplace = held at rest, off = none")
    parser.add_argument("--floor", action="store_true",
                        help="keep the feet at or above the floor (default: heights from the estimate)")
    add_smooth_argument(parser)
    add_foot_lock_argument(parser)
    add_anchor_argument(parser)
    add_mirror_argument(parser)
    parser.add_argument("--lock-timeout", type=float, default=120.0, metavar="SECONDS",
                        help="how long to wait for other writers of --out (default 120); after that the baked "
                             "takes are saved beside it and the run fails, naming that file")


def expand_inputs(inputs, is_imu_file):
    """Files as given, folders expanded to their IMU files (sorted). Missing paths stay in the list
    (they fail as files, reported with the others); an empty folder is an InputError."""
    out = []
    for p in inputs:
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.is_file() and is_imu_file(q))
            if not found:
                raise InputError(f"no IMU files ({formats.listing()}) in this folder", path=p)
            out += found
        else:
            out.append(p)
    return out


def export_fbx_all(ext, results, folder):
    """Each baked take to folder/<action>.fbx with Blender's FBX exporter; returns how many failed."""
    import bpy
    from gaip_mocap.blender.export_take import export_take
    failed = 0
    for r in results:
        if r.error:
            continue
        try:
            path = export_take(bpy.data.objects[r.armature], bpy.data.actions[r.action], Path(folder) / f"{r.action}.fbx")
            print(f"fbx     {r.path} -> {path}", flush=True)
        except Exception as exc:  # one export must not stop the others; it fails the run
            failed += 1
            print(f"FAILED  {r.path}: baked to Action {r.action!r}, but the FBX export failed ({exc})",
                  file=sys.stderr, flush=True)
    return failed


def run(args):
    if args.out.suffix.lower() != ".blend":
        raise InputError("--out must be a .blend file", path=args.out)
    from ..bpy_process import import_bpy, load_extension
    bpy = import_bpy()
    ext = load_extension()
    from gaip_mocap.blender import blend_file
    baking = ext.blender.baking
    errors = ext.gaip_blender.errors
    paths = expand_inputs(args.inputs, ext.gaip_blender.importers.is_imu_file)
    t0 = time.perf_counter()
    try:
        blend_file.check_writable(args.out)  # before any work: a read-only folder fails now, not after
        lock_timeout = getattr(args, "lock_timeout", blend_file.LOCK_TIMEOUT_S)
        synced = blend_file.open_blend(args.out, lock_timeout)
        if args.out.is_file():
            print(f"opened {args.out} (adding to it)")
        engine = baking.get_engine(args.model, threads=args.threads, smooth=getattr(args, "smooth", None),
                                     foot_lock=foot_lock_of(args), anchor=getattr(args, "anchor", None),
                                     mirror=mirror_of(args))
        scene = bpy.context.scene
        target = baking.NEW if args.armature == "new" else args.armature
        n = len(paths)
        results, obj = baking.bake_files(
            scene, paths, engine, args.mode, target, args.scheme, bvh_dir=args.bvh_dir,
            progress=lambda i, total, p: print(f"[{i + 1}/{total}] {p}", flush=True),
            translation=getattr(args, "translation", "on"), floor=getattr(args, "floor", False))
    except errors.GaipError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    fbx_dir = getattr(args, "fbx_dir", None)  # callers building args by hand may leave it out
    fbx_failed = export_fbx_all(ext, results, fbx_dir) if fbx_dir is not None else 0
    for line in baking.summary_lines(results)[:-1]:
        print(line, file=sys.stdout if line.startswith(("ok", "note")) else sys.stderr, flush=True)
    baked = [r for r in results if not r.error]
    if baked:
        scene.frame_set(scene.frame_start)
        arm_name = obj.name
        own = {"actions": [r.action for r in baked], "objects": [obj.name] if target == baking.NEW else []}
        try:
            report = blend_file.save_merged(args.out, synced, scene, lock_timeout, own=own)
        except errors.GaipError as exc:  # the lock timed out: the message names where the takes are
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 1
        except Exception as exc:  # bpy raises RuntimeError("Error: cannot write ...") on a full disk etc.
            reason = str(exc).removeprefix("Error: ").strip()
            print(f"error: {args.out}: could not write the .blend ({reason}); {len(baked)} baked take(s) not "
                  "saved" + (", the existing file is unchanged" if args.out.is_file() else ""),
                  file=sys.stderr, flush=True)
            return 1
        keyed = sorted({r.translation for r in baked})
        print(f"wrote {report.path}: {len(baked)} Action(s) on armature {arm_name!r}, mode {args.mode}, "
              f"model {engine.card.get('version')}, translation {'/'.join(keyed)}")
        merged = report.appended["actions"]
        if merged:
            print(f"kept {len(merged)} Action(s) another bake saved meanwhile: {', '.join(merged)}")
    summary = baking.summary_lines(results)[-1]
    if fbx_failed:
        summary += f", {fbx_failed} FBX export(s) failed"
    print(f"summary: {summary} in {time.perf_counter() - t0:.1f} s" + ("" if baked else "; nothing written"))
    return 0 if all(r.ok for r in results) and n and not fbx_failed else 1

"""Score a model on mocap files (IMUs synthesised on the fly) or on IMU files that carry ground truth.

  python -m gaip_blender evaluate --model MODEL.onnx --source PATH... [--skeleton-map JSON]
         [--mode offline|online] [--noise SPEC] [--seed N] [--json OUT] [--smpl-model SMPL.npz]
         [--calibrate | --no-calibrate] [--tpose-deg D] [--hold-deg D] [--online-blend on|off]
         [--smooth SIGMA] [--foot-lock on|off] [--anchor STRENGTH]

--calibrate puts the live calibration in the loop (mocap sources only): the hold and T-pose the wizard
asks for are synthesised with the take's own sensors (same seed: same mounting offsets, bias and site
errors as without it) and a performer whose T-pose is off by --tpose-deg per joint (default 3) and
whose hold is off by --hold-deg (default 2), gaip_blender.calibration calibrates on them, and the
take's raw readings are calibrated before scoring (mocap_data.calibration_synth). Without it a
mounting offset reaches the model as an uncorrected rotation; with it only the calibration's residual
does, reported per sensor (JSON "calibration" per sequence and aggregated). --noise field (realistic
sensors strapped on 10-20 degrees off) implies --calibrate; --no-calibrate scores it uncorrected.

A source is a mocap file or folder (any format mocap_data.motion reads; six IMUs are synthesised
with mocap_data.imu_synth, with the sensor realism of --noise: none, light, realistic, or
key=value,... as for `synth`), or an IMU file with ground truth (a .gtake written by `synth`, a DIP-IMU
.pkl). Folders are searched for both. Offline runs each whole sequence through the bidirectional
graph; online uses the exact live protocol (20 past + current + 5 future frames, output at index 20;
gaip_blender.online_protocol), with each frame blended over the five windows that hold it as the live
stream does (gaip_blender.online_blend; --online-blend off reads index 20 alone, the paper's protocol;
the JSON says which under "online_blend"). --smooth is the engine's output smoothing
(gaip_blender.output_smoothing: a Gaussian of SIGMA frames over time, no added latency online; default
the engine's, 0 scores the network's raw output; the JSON records it under "smooth", and the ground truth's own jitter under "truth_jitter", per sequence and
as {mean, std}, for scale: mocap jitters too). Metrics: mocap_data.metrics (SIP, angular, position error, jitter in
100 m/s^3; mesh error only with --smpl-model, your own SMPL .npz, else null). Per-sequence means, then the mean
and std over sequences. --foot-lock (default on, as in a bake) scores the legs the foot lock keys when the
model has a root translation (gaip_blender.foot_lock); the JSON says under "foot_lock" whether it acted.
--anchor (default the engine's) turns each sensor bone towards its measured orientation
(gaip_blender.sensor_anchor; 0 scores the network's own sensor bones); the JSON records it under "anchor".
A file that fails is reported and skipped; the exit status is then 1.
Root translation (devtools/translation_report.py, mocap_data.translation_metrics): root_err_cm,
drift_pct and foot_skate_cm_s join the metrics, scored beside two baselines (in place; the pelvis
sensor's acceleration integrated twice), whose aggregates go under "baselines" in the JSON.
"""
import argparse
import json
import sys
import zlib
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import GaipError, InputError, ModelError

from .anchor_option import add_anchor_argument
from .mirror_option import add_mirror_argument, mirror_of
from .foot_lock_option import add_foot_lock_argument, foot_lock_of
from .smooth_option import add_smooth_argument

IMU_GT_SUFFIXES = (".gtake", ".pkl")


def add_arguments(parser):
    parser.add_argument("--model", required=True, type=Path, help="the .onnx model (its card beside it)")
    parser.add_argument("--card", type=Path, default=None, help="model card (default: MODEL with .json)")
    parser.add_argument("--source", required=True, nargs="+", type=Path, metavar="PATH",
                        help="mocap file/folder or IMU file with ground truth")
    parser.add_argument("--skeleton-map", type=Path, default=None, help="JSON joint map for an unknown BVH rig")
    parser.add_argument("--mode", choices=("offline", "online"), default="offline")
    parser.add_argument("--noise", default="none", help="sensor realism for synthesised IMUs (see synth)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor realism (default 0)")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the results as JSON")
    parser.add_argument("--smpl-model", type=Path, default=None,
                        help="your SMPL model (.npz) for the mesh error; without it mesh_cm is null")
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads (default 1)")
    parser.add_argument("--online-blend", choices=("on", "off"), default="on",
                        help="online mode: blend the windows that hold each frame (on, what the live stream "
                             "does) or read index 20 alone (off, the paper's protocol)")
    add_smooth_argument(parser)
    add_foot_lock_argument(parser)
    add_anchor_argument(parser)
    add_mirror_argument(parser)
    parser.add_argument("--calibrate", action=argparse.BooleanOptionalAction, default=None,
                        help="synthesise a calibration session and calibrate the take's raw readings before "
                             "scoring (default: on for --noise field, else off)")
    parser.add_argument("--tpose-deg", type=float, default=None, metavar="D",
                        help="with --calibrate: the performer's T-pose error per joint, degrees (default 3)")
    parser.add_argument("--hold-deg", type=float, default=None, metavar="D",
                        help="with --calibrate: the held sensor's alignment error, degrees (default 2)")


def _motion_api():
    try:
        from gaip_mocap.mocap_data.motion import iter_motion_files, load_smpl_motion
    except ImportError as exc:
        return None, None, exc
    return iter_motion_files, load_smpl_motion, None


def collect(sources):
    """[(path, kind)] with kind 'imu' (IMU file with ground truth) or 'motion'."""
    iter_motion_files, _, missing = _motion_api()
    out = []
    for src in sources:
        if src.is_dir():
            found = [(p, "imu") for p in sorted(src.rglob("*")) if p.suffix.lower() in IMU_GT_SUFFIXES]
            if iter_motion_files is not None:
                found += [(Path(p), "motion") for p in sorted(iter_motion_files(src))]
            if not found:
                raise InputError("no takes or supported mocap files in this folder", path=src)
            out += found
        elif src.is_file():
            out.append((src, "imu" if src.suffix.lower() in IMU_GT_SUFFIXES else "motion"))
        else:
            raise InputError("no such file or folder", path=src)
    if missing is not None and any(kind == "motion" for _, kind in out):
        raise GaipError(f"mocap sources need the mocap readers (mocap_data.motion), not available: {missing}")
    return out


def load_sequence(path, kind, args, realism, fps):
    """-> (name, ori, acc, valid or None, gt_pose, reader notes, gt_trans or None)."""
    if kind == "imu":
        from gaip_mocap.gaip_blender.importers import load_imu_file

        rec = load_imu_file(path)
        if rec.gt_pose is None:
            raise InputError("the file carries no ground-truth pose to score against", path=path)
        _check_fps(rec.fps, fps, path)
        return rec.name, rec.require_calibrated(), rec.acc, rec.valid, rec.gt_pose, list(rec.notes), rec.gt_trans
    from gaip_mocap.mocap_data.imu_synth import synthesize

    _, load_smpl_motion, _ = _motion_api()
    motion = load_smpl_motion(path, skeleton_map=args.skeleton_map, fps=fps)
    seed = (args.seed * 1_000_003 + zlib.crc32(path.name.encode())) % 2 ** 32  # same rule as `synth`
    ori, acc = synthesize(motion, rng=seed, realism=realism)
    from gaip_mocap.mocap_data.motion.anatomy import motion_warning

    warn = motion_warning(motion)  # a mis-twisted retarget scores against a wrong ground truth
    if warn:
        print(f"warning: {path}: {warn}", file=sys.stderr, flush=True)
    return (getattr(motion, "name", "") or path.stem, ori, acc, None, motion.local_rots, [warn] if warn else [],
            motion.trans)


def calibrate_sequence(path, kind, gt, gt_trans, args, realism, fps):
    """--calibrate: the take's IMUs after a synthesised calibration session -> (ori, acc, report)."""
    from gaip_mocap.gaip_blender.calibration import CalibrationError
    from gaip_mocap.mocap_data.calibration_synth import calibrated_take, session_from

    if kind != "motion" or gt_trans is None:
        raise InputError("--calibrate synthesises the calibration of mocap sources; an IMU file carries its own",
                         path=path)
    seed = (args.seed * 1_000_003 + zlib.crc32(path.name.encode())) % 2 ** 32  # the same sensors as without it
    session = session_from(getattr(args, "tpose_deg", None), getattr(args, "hold_deg", None))
    try:
        return calibrated_take(gt, gt_trans, fps, realism, seed=seed, session=session)
    except CalibrationError as exc:   # the synthesised session failed the wizard's own quality check
        raise InputError(f"the synthesised calibration was rejected: {exc}", path=path) from None


def _check_fps(have, want, path):
    if abs(have - want) > 0.01 * want:
        raise InputError(f"recorded at {have:g} fps but the model expects {want:g} fps", path=path, field="fps")


def evaluate(engine, items, args, realism, log=print):
    from gaip_mocap.mocap_data import metrics as M

    from ..translation_report import sequence_entry
    per_seq, failures = [], []
    for i, (path, kind) in enumerate(items, 1):
        try:
            name, ori, acc, valid, gt, notes, gt_trans = load_sequence(path, kind, args, realism, engine.fps)
            calib = None
            if getattr(args, "calibrate", False):
                ori, acc, calib = calibrate_sequence(path, kind, gt, gt_trans, args, realism, engine.fps)
            sol = engine.solve(ori, acc, valid, mode=args.mode, source=path)
            bad = np.flatnonzero(~np.isfinite(sol.pose).all(axis=(1, 2, 3)))
            if bad.size:  # a broken model must fail the run, not fill the table with NaN
                raise ModelError(f"{path}: the model's output is not finite at {bad.size} frame(s), first at "
                                 f"frame {int(bad[0])}")
            m = M.sequence_metrics(sol.pose, gt, fps=engine.fps, smpl_model=args.smpl_model)
            truth_jitter = M.jitter_of_positions(M.joint_positions(np.asarray(gt, np.float64)), engine.fps) / 100.0
            entry = {"name": name, "source": str(path), "frames": int(len(gt)),
                     "filled_samples": int(sol.filled.sum()), **m, "truth_jitter": truth_jitter,
                     **sequence_entry(sol, acc, gt, gt_trans, engine.fps)}
            if notes:  # what the reader found (damaged records, gaps, invalid samples): never silent
                entry["notes"] = notes
            if calib is not None:
                entry["calibration"] = calib
            per_seq.append(entry)
            log(f"[{i}/{len(items)}] {path}: {len(gt)} frames")
        except GaipError as exc:
            failures.append({"source": str(path), "error": str(exc)})
            print(f"[{i}/{len(items)}] error: {exc}", file=sys.stderr, flush=True)
    return per_seq, failures


def result_json(model, mode, per_seq):
    from gaip_mocap.mocap_data.metrics import aggregate

    return {"model": str(model), "mode": mode, "sequences": len(per_seq),
            "frames": int(sum(s["frames"] for s in per_seq)), "metrics": aggregate(per_seq),
            "per_sequence": per_seq}


def format_table(result):
    cols = (("sip_deg", "SIP err (deg)"), ("ang_deg", "Ang err (deg)"), ("pos_cm", "Pos err (cm)"),
            ("jitter", "Jitter (100m/s^3)"), ("mesh_cm", "Mesh err (cm)"))
    width = max([len("sequence")] + [len(s["name"]) for s in result["per_sequence"]] + [len("mean ± std")])
    head = f"{'sequence':<{width}}  {'frames':>7}  " + "  ".join(f"{t:>17}" for _, t in cols)
    lines = [head, "-" * len(head)]

    def cell(v):
        return f"{'n/a':>17}" if v is None else f"{v:>17.2f}"

    for s in result["per_sequence"]:
        lines.append(f"{s['name']:<{width}}  {s['frames']:>7}  " + "  ".join(cell(s[k]) for k, _ in cols))
    lines.append("-" * len(head))
    agg = result["metrics"]
    lines.append(f"{'mean ± std':<{width}}  {result['frames']:>7}  " + "  ".join(
        f"{'n/a':>17}" if agg[k] is None else f"{agg[k]['mean']:>9.2f} ± {agg[k]['std']:<5.2f}" for k, _ in cols))
    note = "; mesh error needs --smpl-model (n/a)" if agg["mesh_cm"] is None else ""
    lines.append(f"model {result['model']}, mode {result['mode']}, {result['sequences']} sequences{note}")
    return "\n".join(lines)


def run(args):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.mocap_data.imu_realism import Realism

    if args.smpl_model is not None:
        from gaip_mocap.mocap_data.smpl_mesh import load_smpl_model

        args.smpl_model = load_smpl_model(args.smpl_model)  # read once, checked before any work
    if args.skeleton_map is not None and not args.skeleton_map.is_file():
        raise InputError("skeleton map not found", path=args.skeleton_map)
    realism = Realism.parse(args.noise)
    if getattr(args, "calibrate", None) is None:
        from gaip_mocap.mocap_data.imu_realism import wants_calibration
        args.calibrate = wants_calibration(args.noise)
    if not args.calibrate and (getattr(args, "tpose_deg", None) is not None
                               or getattr(args, "hold_deg", None) is not None):
        raise InputError("--tpose-deg and --hold-deg describe the calibration session: add --calibrate")
    if args.calibrate:
        from gaip_mocap.mocap_data.calibration_synth import session_from
        session_from(args.tpose_deg, args.hold_deg)   # checked before any work
    engine = Engine(args.model, args.card, threads=args.threads,
                    online_blend=getattr(args, "online_blend", "on") == "on",
                    smooth=getattr(args, "smooth", None), foot_lock=foot_lock_of(args),
                    anchor=getattr(args, "anchor", None), mirror=mirror_of(args))  # verified before any work
    items = collect(args.source)
    per_seq, failures = evaluate(engine, items, args, realism)
    if not per_seq:
        raise GaipError(f"no sequence could be evaluated ({len(failures)} failed)")
    from ..translation_report import add_to_result, format_table as translation_table
    result = add_to_result(result_json(args.model, args.mode, per_seq), per_seq, engine)
    if args.mode == "online":
        result["online_blend"] = engine.online_blend
    result["smooth"] = engine.smooth
    result["anchor"] = engine.anchor
    result["mirror"] = engine.mirror and args.mode == "offline"   # what the scored pose had
    result["foot_lock"] = engine.foot_lock and engine.translation is not None   # what the scored pose had
    tj = [s["truth_jitter"] for s in per_seq]
    result["truth_jitter"] = {"mean": float(np.mean(tj)), "std": float(np.std(tj))}
    if args.calibrate:
        from gaip_mocap.mocap_data.calibration_synth import aggregate as aggregate_calibration
        result["calibration"] = {"noise": realism.as_dict(), "seed": args.seed,
                                 **aggregate_calibration([s["calibration"] for s in per_seq])}
    print(format_table(result))
    if args.calibrate:
        c = result["calibration"]
        print(f"calibration residual {c['mean_deg']['mean']:.2f} deg mean over sensors (uncorrected mounting "
              f"{c['uncorrected_mean_deg']['mean']:.2f} deg); per sensor: " + ", ".join(
                  f"{k} {v['mean']:.1f}" for k, v in c["per_sensor_deg"].items()))
    print()
    print(translation_table(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    if failures:
        print(f"{len(failures)} of {len(items)} sources failed", file=sys.stderr)
        return 1
    return 0

"""Root translation figures of a pose + translation model pair on the corpus cache, beside the baselines.

    python -m models.translation_eval [--pose models/gaip.onnx] [--translation models/translation.onnx]
           [--cache cache/corpus] [--splits val,holdout,crosslab] [--noise none|light|realistic|...]
           [--json OUT] [--markdown] [--smooth SIGMA] [--foot-lock on|off] [--foot-weight W]
           [--stride-gain G] [--joints-sigma S] [--mirror on|off]

Splits: val and crosslab of the corpus, and holdout = the train clips models/translation_data.py keeps
out of translation training (the pose model trained on them). Each clip is solved by
gaip_blender.engine (offline and online) and scored by mocap_data.translation_metrics against its
ground truth, beside the two baselines (in place; the pelvis sensor's acceleration integrated twice),
overall and per activity (mocap_data.activity). Beside them, as a reference, `planted_truth`: the same
fusion fed with the ground truth's own contacts and joints; its drift is what planting the feet cannot
remove on that motion (the last column of --markdown). --noise re-synthesises the IMUs from the clip's motion
with mocap_data.imu_realism (seeded per clip) instead of the cache's clean ones. --smooth: the engine's
output smoothing, sigma in frames (default the engine's; 0: off); the keyed joints, and so the foot
skating, are the smoothed ones, as in a bake. --foot-lock (default on, as in a bake): the legs the foot lock
keys (gaip_blender.foot_lock); off scores the feet as the pose has them. --foot-weight, --stride-gain and
--joints-sigma (the Gaussian the translation graph's joints are smoothed with, gaip_blender.translation)
override the translation card's values, as experiments. --mirror: the offline solves' mirror mean
(gaip_blender.mirror_mean; default on, the engine's); online solves never mirror.
"""
import argparse
import json
import sys
import zlib
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.output_smoothing import check_sigma
from gaip_mocap.mocap_data import translation_metrics as TM
from gaip_mocap.mocap_data.activity import ACTIVITIES, LOCOMOTION, activity_of
from gaip_mocap.mocap_data.root_truth import planted_truth

from .data import read_cache
from .translation_data import is_holdout

SPLITS = ("val", "holdout", "crosslab")
METHODS = ("estimate",) + TM.BASELINES
# a reference, not a method: the ground truth's own planted feet (mocap_data.root_truth.planted_truth)
REFERENCE = "planted_truth"


def split_clips(cache, split):
    if split == "holdout":
        return [c for c in read_cache(cache, "train") if is_holdout(c)]
    return read_cache(cache, split)


def imu_of(clip, realism=None, seed=0):
    """(ori, acc) of a clip: the cache's clean IMUs, or re-synthesised with sensor realism."""
    if realism is None or not realism.active():
        return clip["ori"], clip["acc"]
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from gaip_mocap.mocap_data.imu_synth import synthesize_from_fk
    glob, pos = forward_kinematics(np.asarray(clip["pose"], np.float64), np.asarray(clip["trans"], np.float64))
    rng = (seed * 1_000_003 + zlib.crc32(str(clip.get("id")).encode())) % 2 ** 32
    ori, acc = synthesize_from_fk(glob, pos, 60.0, rng=rng, realism=realism)
    return ori.astype(np.float32), acc.astype(np.float32)


def score_clip(engine, clip, mode, realism=None):
    ori, acc = imu_of(clip, realism)
    sol = engine.solve(ori, acc, mode=mode)
    m = TM.with_baselines(sol.trans, sol.joints, acc, clip["joints"], engine.fps)
    true = np.asarray(clip["joints"], np.float64)
    m[REFERENCE] = TM.root_errors(planted_truth(true, engine.fps), true[:, 0], engine.fps)
    return {"id": clip.get("id"), "file": clip.get("file"), "activity": activity_of(clip.get("file", "")),
            "frames": int(len(ori)), **m}


def solved_means(engine, clips, mode="offline", keys=("drift_pct", "foot_skate_cm_s"), extra=None):
    """(mean of each key, NaN where no clip has it) of the clips solved by engine in `mode` from their cache
    IMUs and scored by translation_metrics.sequence_metrics; the means are aggregate's, over the clips that have
    the figure. extra(clip, solution) -> {key: value or None}: more figures of the same solve."""
    rows = []
    for clip in clips:
        sol = engine.solve(clip["ori"], clip["acc"], mode=mode)
        row = TM.sequence_metrics(sol.trans, sol.joints, clip["joints"], engine.fps)
        rows.append(row if extra is None else {**row, **extra(clip, sol)})
    agg = TM.aggregate(rows, keys)
    return tuple(float("nan") if agg[k] is None else agg[k]["mean"] for k in keys)


def summarise(per_clip):
    out = {"clips": len(per_clip)}
    def block(rows):
        out = {m: TM.aggregate([c[m] for c in rows if c[m] is not None]) for m in METHODS}
        if all(REFERENCE in c for c in rows):
            out[REFERENCE] = TM.aggregate([c[REFERENCE] for c in rows], ("root_err_cm", "drift_pct"))
        return out

    out = {"clips": len(per_clip), **block(per_clip)}
    groups = {}
    for act in ACTIVITIES:
        rows = [c for c in per_clip if c["activity"] == act]
        if rows:
            groups[act] = {"clips": len(rows), **block(rows)}
    out["by_activity"] = groups
    loco = [c for c in per_clip if c["activity"] in LOCOMOTION]
    if loco:
        out["locomotion"] = {"clips": len(loco), **block(loco)}
    return out


def evaluate_cache(pose_onnx, translation_onnx, cache, splits=SPLITS, modes=("offline", "online"),
                   realism=None, per_clip=None, smooth=None, foot_lock=True, foot_weight=None, stride_gain=None,
                   joints_sigma=None, mirror=None):
    """{split: {"offline": summary, "online": summary}}; per_clip (a list) collects every clip's row."""
    from gaip_mocap.gaip_blender.engine import Engine
    engine = Engine(pose_onnx, threads=1, translation=translation_onnx or True, smooth=smooth, foot_lock=foot_lock,
                    mirror=mirror)
    if engine.translation is None:
        raise SystemExit(f"{pose_onnx}: {engine.translation_note}")
    if foot_weight is not None:  # an experiment: the card's fusion weight overridden
        engine.translation.foot_weight = float(foot_weight)
    if stride_gain is not None:
        engine.translation.stride_gain = float(stride_gain)
    if joints_sigma is not None:
        engine.translation.joints_sigma = check_sigma(joints_sigma)
    res = {}
    for split in splits:
        clips = split_clips(cache, split)
        res[split] = {}
        for mode in modes:
            rows = [score_clip(engine, c, mode, realism) for c in clips]
            if per_clip is not None:
                per_clip += [{"split": split, "mode": mode, **r} for r in rows]
            res[split][mode] = summarise(rows)
    return res


def _cell(agg, key):
    a = agg.get(key) if agg else None
    return "–" if not a else f"{a['mean']:.1f} ± {a['std']:.1f}"


def markdown(res):
    """One table: split / group, mode, then the three metrics for estimate | in place | acc integration,
    and the planted ground truth's drift."""
    head = ("| split | clips | group | mode | root err cm (est / in place / acc) | drift % (est / in place / acc) "
            "| foot skate cm/s (est / in place / acc) | drift % of the planted truth |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for split, modes in res.items():
        for mode, s in modes.items():
            groups = [("all", s)] + ([("walking + running", s["locomotion"])] if "locomotion" in s else []) + \
                     [(a, g) for a, g in s["by_activity"].items()]
            for name, g in groups:
                cells = [" / ".join(_cell(g[m], k) for m in METHODS) for k in TM.KEYS]
                cells.append(_cell(g.get(REFERENCE), "drift_pct"))
                lines.append(f"| {split} | {g['clips']} | {name} | {mode} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    from gaip_mocap.mocap_data.imu_realism import Realism
    ap = argparse.ArgumentParser(prog="python -m models.translation_eval", description=__doc__.split("\n")[0])
    ap.add_argument("--pose", default="models/gaip.onnx")
    ap.add_argument("--translation", default=None, help="translation .onnx (default: the one the pose card names)")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--splits", default=",".join(SPLITS))
    ap.add_argument("--modes", default="offline,online")
    ap.add_argument("--noise", default="none")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--smooth", type=float, default=None, metavar="SIGMA",
                    help="output smoothing, sigma in frames (default: the engine's; 0: off)")
    ap.add_argument("--foot-lock", choices=("on", "off"), default="on",
                    help="lock planted feet by leg IK as a bake does (default on)")
    ap.add_argument("--foot-weight", type=float, default=None,
                    help="the fusion's foot_weight instead of the translation card's (an experiment)")
    ap.add_argument("--stride-gain", type=float, default=None,
                    help="the fusion's stride_gain instead of the translation card's (an experiment)")
    ap.add_argument("--joints-sigma", type=check_sigma, default=None, metavar="S",
                    help="smooth the translation graph's joints by S frames instead of the card's (an experiment)")
    ap.add_argument("--mirror", choices=("on", "off"), default="on",
                    help="offline solves average each take's solve with its mirror image's (default on, the engine's)")
    args = ap.parse_args(argv)
    if args.smooth is None:
        from gaip_mocap.gaip_blender.output_smoothing import DEFAULT_SIGMA
        args.smooth = DEFAULT_SIGMA
    rows = []
    res = evaluate_cache(args.pose, args.translation, args.cache, args.splits.split(","), args.modes.split(","),
                         Realism.parse(args.noise), rows, args.smooth,
                         args.foot_lock == "on", args.foot_weight, args.stride_gain, args.joints_sigma,
                         args.mirror == "on")
    print(markdown(res))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"noise": args.noise, "smooth": args.smooth,
                                         "foot_lock": args.foot_lock == "on",
                                         "foot_weight": args.foot_weight, "stride_gain": args.stride_gain,
                                         "joints_sigma": args.joints_sigma, "mirror": args.mirror == "on",
                                         "summary": res,
                                         "per_clip": rows}, indent=1))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

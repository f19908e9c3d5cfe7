"""What the foot lock buys and costs, per setting: foot skating, pose angle, position and jitter of the
locked legs beside the unlocked ones, on splits of the corpus cache.

    python -m gaip_mocap.devtools.foot_lock_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--splits val,crosslab_select] [--mode offline] [--setting JSON ...]

Each clip is solved once by the engine with the foot lock off (output smoothing at its default), then
locked with gaip_blender.foot_lock.lock_take under each --setting (LockState's keywords as JSON, e.g.
'{"max_slide": 0.1}'; '{}' = the defaults) and scored: foot_skate_cm_s (mocap_data.translation_metrics)
and the pose metrics (mocap_data.metrics), mean over the split's clips. The first row of a split is the
unlocked pose. The defaults in gaip_blender/foot_lock.py were chosen with this on the selection splits
(val and HDM05 actor bd): the smallest angle cost whose skating is at most 2 cm/s on both.
"""
import argparse
import json
import sys

import numpy as np


def score(clips, solved, settings):
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    from gaip_mocap.gaip_blender.foot_lock import lock_take
    from gaip_mocap.mocap_data import metrics as PM
    from gaip_mocap.mocap_data import translation_metrics as TM
    rows = []
    for clip, sol in zip(clips, solved):
        pose = sol.pose if settings is None else lock_take(sol.pose, sol.trans, sol.contact, **settings)
        true = np.asarray(clip["joints"], np.float64)
        skate = TM.sequence_metrics(sol.trans, root_relative_joints(pose), true)["foot_skate_cm_s"]
        m = PM.sequence_metrics(pose, clip["pose"])
        rows.append([np.nan if skate is None else skate, m["ang_deg"], m["pos_cm"], m["jitter"]])
    return np.nanmean(np.array(rows, float), axis=0)


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.models.translation_eval import split_clips
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.foot_lock_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--splits", default="val,crosslab_select")
    ap.add_argument("--mode", choices=("offline", "online"), default="offline")
    ap.add_argument("--setting", action="append", default=None, metavar="JSON",
                    help="LockState keywords as JSON (repeatable; default: '{}', the module's defaults)")
    args = ap.parse_args(argv)
    settings = [json.loads(s) for s in (args.setting or ["{}"])]
    engine = Engine(args.model, threads=1, foot_lock=False)
    if engine.translation is None:
        raise SystemExit(f"{args.model}: {engine.translation_note}")
    print("| split | setting | foot skate cm/s | angle deg | position cm | jitter |")
    print("|---|---|---|---|---|---|")
    for split in args.splits.split(","):
        clips = split_clips(args.cache, split)
        solved = [engine.solve(c["ori"], c["acc"], mode=args.mode) for c in clips]
        base = score(clips, solved, None)
        print(f"| {split} ({len(clips)} clips, {args.mode}) | unlocked | " + " | ".join(f"{v:.2f}" for v in base) + " |",
              flush=True)
        for st in settings:
            v = score(clips, solved, st)
            print(f"| {split} | `{json.dumps(st)}` | {v[0]:.2f} | {v[1]:.2f} ({v[1] - base[1]:+.2f}) | "
                  f"{v[2]:.2f} | {v[3]:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

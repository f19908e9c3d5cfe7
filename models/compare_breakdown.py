"""Where the error of the models.compare runs comes from: offline metrics per group of clips.

    python -m models.compare_breakdown [--runs runs/compare] [--cache cache/corpus] [--split val]
                                       [--metric pos_cm] [--variants gaip,transpose,...] [--paired A,B]

Groups: the clip's source folder and subject for the validation split (CMU 1 vs CMU 94 Indian dance),
the HDM05 motion class (the folder under hdm05/) for the cross-lab split. Prints a markdown table
(mean over the group's sequences) and the group's clip count, frames and ground-truth jitter.
--paired A,B adds, per pair of run folders, the mean per-sequence difference A - B and the share of
sequences where A has the lower error (a paired view: the spread between sequences is much larger than
the differences between variants).
"""
import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from gaip_mocap.mocap_data import metrics as M

from .data import read_cache


def group_of(clip):
    parts = str(clip.get("file", clip.get("id", "?"))).split("/")
    if parts[0] == "hdm05" and len(parts) > 1:
        return f"hdm05/{parts[1]}"
    return f"{clip.get('source')} {clip.get('subject')}"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.compare_breakdown", description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="runs/compare")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--split", default="val")
    ap.add_argument("--metric", default="pos_cm", choices=("sip_deg", "ang_deg", "pos_cm", "jitter"))
    ap.add_argument("--variants", help="comma-separated run folder names (default: all with model.onnx)")
    ap.add_argument("--paired", action="append", default=[], metavar="A,B", help="paired comparison of two runs")
    args = ap.parse_args(argv)
    from gaip_mocap.gaip_blender.engine import Engine

    runs = sorted(p.parent for p in Path(args.runs).glob("*/model.onnx"))
    if args.variants:
        wanted = args.variants.split(",")
        runs = sorted((r for r in runs if r.name in wanted), key=lambda r: wanted.index(r.name))
    if not runs:
        raise SystemExit(f"no */model.onnx under {args.runs}")
    clips = read_cache(args.cache, args.split)
    groups = defaultdict(list)
    for i, clip in enumerate(clips):
        groups[group_of(clip)].append(i)
    table, per_run = {}, {}
    for run in runs:
        engine = Engine(run / "model.onnx", run / "model.json", threads=1, smooth=0, foot_lock=False, anchor=0,
                        mirror=False)
        per = [M.sequence_metrics(engine.solve(c["ori"], c["acc"]).pose, c["pose"], fps=engine.fps)[args.metric]
               for c in clips]
        table[run.name] = {g: float(np.mean([per[i] for i in idx])) for g, idx in groups.items()}
        table[run.name]["all"] = float(np.mean(per))
        per_run[run.name] = np.array(per)
    gt = {g: float(np.mean([M.jitter_of_positions(M.joint_positions(clips[i]["pose"]), 60.0) / 100
                            for i in idx])) for g, idx in groups.items()}
    names = [r.name for r in runs]
    print(f"{args.split}, offline {args.metric} (mean over sequences)\n")
    print("| group | clips | frames | GT jitter | " + " | ".join(names) + " |")
    print("|" + "---|" * (len(names) + 4))
    for g in sorted(groups) + ["all"]:
        idx = groups.get(g, range(len(clips)))
        frames = sum(len(clips[i]["pose"]) for i in idx)
        jit = f"{gt[g]:.1f}" if g in gt else ""
        print(f"| {g} | {len(idx)} | {frames} | {jit} | " + " | ".join(f"{table[n][g]:.2f}" for n in names) + " |")
    for pair in args.paired:
        a, _, b = pair.partition(",")
        if a not in per_run or b not in per_run:
            raise SystemExit(f"--paired {pair}: both must be among {names}")
        d = per_run[a] - per_run[b]
        print(f"\npaired {a} - {b}: mean {d.mean():+.2f} (std {d.std():.2f}) over {len(d)} sequences; "
              f"{a} lower on {(d < 0).mean() * 100:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())

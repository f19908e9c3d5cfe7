"""Online stride scaling: how far back the live stream looks for gait cycles (gaip_blender.stride_stream's
CAUSAL_HORIZON_S), and whether it should scale at all: the figures the translation card's fusion.zupt_online
and that constant were chosen on.

    python -m gaip_mocap.devtools.stride_online_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--horizons 0.75,1,1.25,1.5,2.5] [--select train,crosslab_select] [--guard val,crosslab_select]
           [--max-rise 0.5] [--report holdout,crosslab_report]

Every clip (mirrored copies left out) is solved online as a bake or the live stream solves it, with the
translation card's fusion, first without online scaling and then with it at each horizon. Printed per
setting: the mean drift (%) of the walking and running clips of each --select split (the training split
without its held-out clips) and of each --report split, and the mean drift and foot skating (cm/s) of the
other motion of each --guard split. The choice: the lowest mean over the --select splits (equal weight per
split) among the horizons whose guard drift rises at most --max-rise over no online scaling, and whose guard
skating does too unless it stays at or under 0 cm/s (translation_fusion's --skate-ceiling 0); none
qualifying, or none beating no online scaling: off. The --report splits choose nothing.
"""
import argparse
import sys

import numpy as np


def clip_groups(cache, select, report, guard):
    """({split: walking/running clips} of select and report, {split: the other clips} of guard): mirrored
    copies left out, and the training split's held-out clips."""
    from gaip_mocap.mocap_data.activity import LOCOMOTION, activity_of
    from gaip_mocap.models.translation_data import is_holdout
    from gaip_mocap.models.translation_eval import split_clips

    def clips(split, walking):
        out = [c for c in split_clips(cache, split) if not c.get("mirrored")
               and (activity_of(c.get("file", "")) in LOCOMOTION) == walking]
        return [c for c in out if not is_holdout(c)] if split == "train" else out

    return ({sp: clips(sp, True) for sp in select.split(",")}, {sp: clips(sp, True) for sp in report.split(",")},
            {sp: clips(sp, False) for sp in guard.split(",")})


def choose(rows, max_rise):
    """rows: [(horizon or None for off, {select split: drift}, {guard split: (drift, skate)})], off first ->
    the chosen horizon (None: off)."""
    _, base_sel, base_guard = rows[0]
    best, best_value = None, float(np.mean(list(base_sel.values())))
    for horizon, sel, guard in rows[1:]:
        ok = all(d - base_guard[sp][0] <= max_rise and (k - base_guard[sp][1] <= max_rise or k <= 0.0)
                 for sp, (d, k) in guard.items())
        value = float(np.mean(list(sel.values())))
        if ok and value < best_value:
            best, best_value = horizon, value
    return best


def main(argv=None):
    from gaip_mocap.gaip_blender import stride_stream
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.models.translation_eval import solved_means
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.stride_online_sweep",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--horizons", default="0.75,1,1.25,1.5,2.5")
    ap.add_argument("--select", default="train,crosslab_select")
    ap.add_argument("--guard", default="val,crosslab_select")
    ap.add_argument("--max-rise", type=float, default=0.5)
    ap.add_argument("--report", default="holdout,crosslab_report")
    args = ap.parse_args(argv)
    engine = Engine(args.model, threads=1)
    tm = engine.translation
    if tm is None or not tm.zupt_strength:
        raise SystemExit(f"{args.model}: its translation card sets no stride scaling (fusion.zupt_strength)")

    select, report, guard = clip_groups(args.cache, args.select, args.report, args.guard)
    print("| online scaling | " + " | ".join(f"{sp} walks drift" for sp in select) + " | "
          + " | ".join(f"{sp} other drift / skate" for sp in guard) + " | "
          + " | ".join(f"{sp} walks drift (report)" for sp in report) + " |")
    print("|---" * (1 + len(select) + len(guard) + len(report)) + "|")
    rows = []
    for horizon in [None] + [float(h) for h in args.horizons.split(",")]:
        tm.zupt_online = horizon is not None
        if horizon is not None:
            stride_stream.CAUSAL_HORIZON_S = horizon
        sel = {sp: solved_means(engine, c, "online")[0] for sp, c in select.items()}
        grd = {sp: solved_means(engine, c, "online") for sp, c in guard.items()}
        rep = {sp: solved_means(engine, c, "online")[0] for sp, c in report.items()}
        rows.append((horizon, sel, grd))
        print(f"| {'off' if horizon is None else f'{horizon:g} s'} | " + " | ".join(f"{v:.2f}" for v in sel.values())
              + " | " + " | ".join(f"{d:.2f} / {k:+.2f}" for d, k in grd.values()) + " | "
              + " | ".join(f"{v:.2f}" for v in rep.values()) + " |", flush=True)
    best = choose(rows, args.max_rise)
    print("chosen: " + ("off (no horizon passes the guards and beats it)" if best is None else
                        f"zupt_online with CAUSAL_HORIZON_S {best:g} s"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
